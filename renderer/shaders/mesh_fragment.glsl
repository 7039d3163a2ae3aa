uniform vec2 u_slab;  // drawn only where u_slab.x <= v_d < u_slab.y (slicing's translucent slabs)
out vec4 frag;
void main() {
  if (!(v_d >= u_slab.x && v_d < u_slab.y)) discard;
  frag = shade();
}
