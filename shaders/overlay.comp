// Status overlay: blends a small text panel into the top-left corner of a
// viewport's final image, in place.
//
// The host rasterises the text (a built-in 5x7 bitmap font) into `mask`, one
// uint per panel pixel: 0 outside the panel's text, 1 a text pixel. The
// panel's background is the image darkened to a quarter (so the text reads on
// any volume); text pixels are white. Pixels outside the panel are not touched.
#version 450

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(binding = 0, rgba8) uniform image2D image;  // the viewport's output, read-write
layout(binding = 1, std430) readonly buffer Mask { uint mask[]; };

layout(push_constant) uniform Params {
  ivec4 sizes;  // panel width, height; image width, height (px)
} p;

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  if (q.x >= p.sizes.x || q.y >= p.sizes.y || q.x >= p.sizes.z || q.y >= p.sizes.w) return;
  vec4 colour = imageLoad(image, q);
  colour.rgb = mask[q.y * p.sizes.x + q.x] != 0u ? vec3(1.0) : 0.25 * colour.rgb;
  imageStore(image, q, vec4(colour.rgb, 1.0));
}
