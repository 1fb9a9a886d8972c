// Texture-slicing DVR, fragment stage: one trilinear sample of the volume
// per slice and pixel, classified by the ray marcher's transfer function
// (256 RGBA unorm16, straight colour, alpha already corrected for one slice
// spacing), written premultiplied for back-to-front "over" blending.
//
// Opacity correction: the table's alpha is for a path of one slice spacing
// s. A ray at angle theta to the slice normal crosses the slices every
// s / cos(theta), so its alpha is 1 - (1 - a)^(1 / cos(theta)); without this
// the image darkens towards the edges of a wide field of view, where the ray
// marcher (fixed steps along each ray) does not.
#version 450

layout(binding = 0, std140) uniform SliceParams {
  mat4 texture_from_world;
  vec4 eye_world;
  vec4 pixel00_world;
  vec4 pixel_dx_dual;
  vec4 pixel_dy_dual;
  vec4 canvas_normal;
  vec4 slice_normal;
  ivec4 image_size;
} u;

layout(binding = 1) uniform sampler3D volume_tex;
layout(binding = 2, std430) readonly buffer TransferFunction { uvec2 tf[256]; };

layout(location = 0) in vec3 point_texture;
layout(location = 1) in vec3 ray_world;
layout(location = 0) out vec4 out_color;

void main() {
  float v = textureLod(volume_tex, point_texture, 0.0).r;
  uvec2 e = tf[int(v * 255.0 + 0.5)];
  vec4 c = vec4(unpackUnorm2x16(e.x), unpackUnorm2x16(e.y));
  if (c.a <= 0.0) discard;
  float cos_theta = abs(dot(normalize(ray_world), u.slice_normal.xyz));
  float a = 1.0 - pow(1.0 - c.a, 1.0 / max(cos_theta, 0.05));
  out_color = vec4(c.rgb * a, a);
}
