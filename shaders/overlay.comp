// Status overlay: a small text panel in the top-left corner of a viewport's
// final image, in place.
//
// The host rasterises the text (a built-in 5x7 bitmap font) into `mask`, one
// uint per panel pixel: 0 outside the panel's text, 1 a text pixel. The
// panel is opaque dark grey (so the text reads on any volume) and its text
// pixels are white. Pixels outside the panel are not touched. The image is
// only written, without a format qualifier: it may be the renderer's RGBA8
// image or a swapchain image of another channel order, which a compute
// shader cannot read without a format on every driver (lavapipe cannot).
#version 450

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(binding = 0) uniform writeonly image2D image;  // the viewport's final image
layout(binding = 1, std430) readonly buffer Mask { uint mask[]; };

layout(push_constant) uniform Params {
  ivec4 sizes;  // panel width, height; image width, height (px)
} p;

const float kPanelGrey = 24.0 / 255.0;  // the panel's background (OverlayStage::kPanelGrey)

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  if (q.x >= p.sizes.x || q.y >= p.sizes.y || q.x >= p.sizes.z || q.y >= p.sizes.w) return;
  const float grey = mask[q.y * p.sizes.x + q.x] != 0u ? 1.0 : kPanelGrey;
  imageStore(image, q, vec4(vec3(grey), 1.0));
}
