// Whole levels of a brick store as volumes, and telling a store path from
// any other volume file: what the renderer's look (ChooseLook) and the
// tests read from a store without streaming it.
//
//   Result<Volume> look = ReadLookLevel(store);  // level 0 for Colin27
#pragma once

#include <cstddef>
#include <string>

#include "client/brick/brick_store.h"
#include "client/volume/volume.h"

namespace cvbar {

// One level of a store as a Volume (for ChooseLook and tests): its dims,
// spacing scaled by 2^level, the store's window and orientation. Errors are
// ReadBrick's (naming the brick).
Result<Volume> ReadLevel(const BrickStore& store, int level);
// The finest level of at most max_voxels (else the coarsest): what the look
// (ChooseLook's histogram) is taken from. Its background heuristic needs
// full resolution: Colin27's window is 62..120 from level 0 (as unbricked),
// 10..119 from level 1 and 11..118 from the coarsest.
Result<Volume> ReadLookLevel(const BrickStore& store, size_t max_voxels = size_t(64) << 20);
// True when `path` ends in .cvbs or starts with the store's magic.
bool IsBrickStorePath(const std::string& path);

}  // namespace cvbar
