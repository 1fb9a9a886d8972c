// Tracker options matching the synthetic rig's scenes, shared by the
// tracker's tests and benchmarks.
#pragma once

#include "server/sim/synthetic_rig.h"
#include "server/vision/tracker.h"

namespace cvbar::test {

inline MarkerSpec Marker(const std::string& name, const std::string& colour) {
  return {name, *NamedMarkerColour(colour)};
}

inline ObjectSpec Point(const std::string& name, const std::string& marker) {
  ObjectSpec o;
  o.name = name;
  o.kind = ObjectSpec::Kind::kPoint;
  o.markers = {marker};
  o.filter.kind = FilterOptions::kNone;
  return o;
}

// The head and wand of the default scene (4 markers), unfiltered.
inline TrackerOptions HeadOptions() {
  TrackerOptions t;
  t.markers = {Marker("head.red", "red"), Marker("head.green", "green"),
               Marker("head.blue", "blue"), Marker("wand.tip", "yellow")};
  ObjectSpec head;
  head.name = "head";
  head.kind = ObjectSpec::Kind::kHead;
  head.markers = {"head.red", "head.green", "head.blue"};
  head.positions = {{-0.07, 0.05, -0.02}, {0.07, 0.05, -0.02}, {0.0, 0.09, -0.02}};
  head.filter.kind = FilterOptions::kNone;
  t.objects = {head, Point("wand", "wand.tip")};
  return t;
}

// The seed's Table-3 bar: two point objects "a" and "b".
inline TrackerOptions BarOptions(bool same_colour) {
  TrackerOptions o;
  o.markers = {Marker("bar.a", "red"), Marker("bar.b", same_colour ? "red" : "green")};
  o.objects = {Point("a", "bar.a"), Point("b", "bar.b")};
  return o;
}

inline TrackerOptions SingleMarkerOptions(const std::string& colour) {
  TrackerOptions o;
  o.markers = {Marker("ball", colour)};
  o.objects = {Point("ball", "ball")};
  return o;
}

// Renders frame k of a scene at fps as a FrameSet stamped with its scene time.
inline FrameSet RenderSet(const SyntheticRig& rig, double t_s, uint64_t k) {
  FrameSet set;
  set.seq = k;
  set.t_capture_ns = static_cast<int64_t>(std::llround(t_s * 1e9));
  for (cv::Mat& img : rig.Render(t_s, k))
    set.frames.push_back({img, set.t_capture_ns, set.seq, ""});
  return set;
}

}  // namespace cvbar::test
