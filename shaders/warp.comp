// Per-projector displacement warp, one invocation per projector pixel.
//
// The eye's DVR image shows the canvas rectangle [x0, x1] x [y0, y1]
// (metres, canvas frame, y up; pixel (0,0) is the top-left, pixel centres at
// +0.5). The projector's canvas calibration gives, per projector pixel, the
// canvas point (x, y) it lights (projector_to_canvas). The projector pixel
// therefore shows the DVR image at that point, sampled bilinearly (taps
// clamped to the image); black where the map is invalid (the host writes a
// far-away sentinel there) or the point is outside the rendered rectangle.
//
// Late correction: the eye image was rendered for the eye at the start of
// the frame; the pixel should show what the newest eye sees at its canvas
// point c, which for points near the correction depth is what the rendered
// eye saw at late.x * c + late.yz (a similarity of the canvas plane,
// client/view/late_correction.h). Identity: late = (1, 0, 0).
//
// The destination is written without a format qualifier, so it may be the
// renderer's RGBA8 image or a swapchain image (B8G8R8A8 or R8G8B8A8 UNORM).
#version 450

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(binding = 0, rgba8) uniform readonly image2D src_image;    // the eye's canvas image
layout(binding = 1) uniform writeonly image2D dst_image;          // the projector's image
// projector_to_canvas, row-major, one (x, y) in metres per projector pixel.
layout(binding = 2, std430) readonly buffer Map { vec2 point_in_canvas[]; };

layout(push_constant) uniform Params {
  vec4 rect;       // x0, y1 (top-left corner, m), source px per metre in x, in y
  vec4 rect_size;  // width, height of the rectangle, m
  ivec4 sizes;     // source width, height; projector width, height (px)
  vec4 late;       // late correction: scale, offset x, offset y (m), unused
} p;

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  if (q.x >= p.sizes.z || q.y >= p.sizes.w) return;
  const vec2 c = p.late.x * point_in_canvas[q.y * p.sizes.z + q.x] + p.late.yz;
  // Offsets from the top-left corner, metres, y down.
  const vec2 d = vec2(c.x - p.rect.x, p.rect.y - c.y);
  vec4 colour = vec4(0.0, 0.0, 0.0, 1.0);
  if (d.x >= 0.0 && d.y >= 0.0 && d.x <= p.rect_size.x && d.y <= p.rect_size.y) {
    const ivec2 src_max = p.sizes.xy - 1;
    const vec2 f = d * p.rect.zw - 0.5;  // continuous source pixel, centres at integers
    const vec2 f0 = floor(f);
    const vec2 w = f - f0;
    const ivec2 i0 = clamp(ivec2(f0), ivec2(0), src_max);
    const ivec2 i1 = clamp(ivec2(f0) + 1, ivec2(0), src_max);
    const vec4 top = mix(imageLoad(src_image, i0), imageLoad(src_image, ivec2(i1.x, i0.y)), w.x);
    const vec4 bottom =
        mix(imageLoad(src_image, ivec2(i0.x, i1.y)), imageLoad(src_image, i1), w.x);
    colour = mix(top, bottom, w.y);
  }
  imageStore(dst_image, q, colour);
}
