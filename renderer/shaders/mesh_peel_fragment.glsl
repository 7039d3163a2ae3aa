// One layer of depth peeling: the nearest fragment of the translucent meshes behind the
// previous layer and in front of the opaque meshes (the depth test keeps the nearest).
uniform int u_layer;           // this layer; 0 has none before it
uniform sampler2D u_previous;  // the previous layer's depth (1: none)
uniform sampler2D u_opaque;    // depth of the opaque meshes
out vec4 frag;
void main() {
  ivec2 px = ivec2(gl_FragCoord.xy);
  if (!(gl_FragCoord.z < texelFetch(u_opaque, px, 0).r)) discard;
  if (u_layer > 0 && !(gl_FragCoord.z > texelFetch(u_previous, px, 0).r)) discard;
  frag = shade();
}
