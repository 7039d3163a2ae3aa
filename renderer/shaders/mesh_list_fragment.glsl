// A translucent fragment into its pixel's list (ray casting): shaded, with its depth, in
// front of the opaque meshes (the depth test runs before the shader: their depth buffer
// is attached, not written). Colour is not written.
layout(early_fragment_tests) in;
layout(binding = 0, r32ui) uniform coherent uimage2D u_heads;  // ~0u: empty
layout(std430, binding = 0) writeonly buffer Nodes {
  uvec4 nodes[];  // next, premultiplied RGBA8, depth bits, 0
};
layout(binding = 0, offset = 0) uniform atomic_uint u_count;    // nodes taken
layout(binding = 0, offset = 4) uniform atomic_uint u_dropped;  // fragments that found none
uniform uint u_capacity;
// A fragment with no node left: counted (saturating, far below 2^32), so that the buffer
// grows and the pass runs again.
void drop() {
  if (atomicCounter(u_dropped) < 0x40000000u) atomicCounterIncrement(u_dropped);
}
void main() {
  // Once the nodes are full, later fragments take none (a few lanes in flight may still
  // count theirs), so the node counter cannot wrap round into nodes still in use.
  if (atomicCounter(u_count) >= u_capacity) {
    drop();
    return;
  }
  uint n = atomicCounterIncrement(u_count);
  if (n >= u_capacity) {
    drop();
    return;
  }
  uint next = imageAtomicExchange(u_heads, ivec2(gl_FragCoord.xy), n);
  nodes[n] = uvec4(next, packUnorm4x8(shade()), floatBitsToUint(gl_FragCoord.z), 0u);
}
