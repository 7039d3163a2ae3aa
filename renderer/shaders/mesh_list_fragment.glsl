// A translucent fragment into its pixel's list (ray casting): shaded, with its depth, in
// front of the opaque meshes (the depth test runs before the shader: their depth buffer
// is attached, not written). Colour is not written.
layout(early_fragment_tests) in;
layout(binding = 0, r32ui) uniform coherent uimage2D u_heads;  // ~0u: empty
layout(std430, binding = 0) writeonly buffer Nodes {
  uvec4 nodes[];  // next, premultiplied RGBA8, depth bits, 0
};
layout(binding = 0, offset = 0) uniform atomic_uint u_count;
uniform uint u_capacity;
void main() {
  uint n = atomicCounterIncrement(u_count);
  if (n >= u_capacity) return;  // counted: the buffer grows and the pass runs again
  uint next = imageAtomicExchange(u_heads, ivec2(gl_FragCoord.xy), n);
  nodes[n] = uvec4(next, packUnorm4x8(shade()), floatBitsToUint(gl_FragCoord.z), 0u);
}
