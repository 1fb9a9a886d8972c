// RayCaster::Cards: where the scene's occluding cards lie in this camera's
// image at one instant (a card may follow a marker), apart from the ray
// casting of ray_caster.cc.
#include <Eigen/Core>

#include "server/sim/ray_caster.h"

namespace cvbar {

namespace {

// The named marker's centre in the world, from its prop's pose.
bool FindMarkerCentre(const SyntheticScene& scene, const std::vector<Rigid3d>& world_from_props,
                      const std::string& name, Eigen::Vector3d* centre_in_world) {
  for (size_t i = 0; i < scene.props.size(); ++i) {
    for (const SyntheticMarker& m : scene.props[i].markers) {
      if (m.name != name) continue;
      *centre_in_world = world_from_props[i] * m.position_in_prop;
      return true;
    }
  }
  return false;
}

}  // namespace

std::vector<PlacedCard> RayCaster::Cards(const SyntheticScene& scene,
                                         const std::vector<Rigid3d>& world_from_props,
                                         double t_s) const {
  std::vector<PlacedCard> out;
  for (const auto& o : scene.occluders) {
    if (o.camera != camera_ || t_s < o.t_begin_s || t_s >= o.t_end_s) continue;
    double cx = o.rect_px.x + 0.5 * o.rect_px.width, cy = o.rect_px.y + 0.5 * o.rect_px.height;
    if (!o.follow_marker.empty()) {
      Eigen::Vector3d centre;
      Eigen::Vector2d pixel;
      if (!FindMarkerCentre(scene, world_from_props, o.follow_marker, &centre) ||
          !((model_.camera_from_world * centre).z() > 1e-6) || !model_.Project(centre, &pixel))
        continue;  // the marker is behind the camera: no card
      cx = pixel.x();
      cy = pixel.y();
    }
    out.push_back({cx - 0.5 * o.rect_px.width, cy - 0.5 * o.rect_px.height,
                   cx + 0.5 * o.rect_px.width, cy + 0.5 * o.rect_px.height, o.colour_bgr});
  }
  return out;
}

}  // namespace cvbar
