#version 450 core
uniform sampler3D u_tex;
out vec4 frag;
void main() {
  const float w[4] = float[](0.3, 0.1, 0.77, 0.55);
  frag = vec4(textureLod(u_tex, vec3((0.5 + w[int(gl_FragCoord.x)]) * 0.5, 0.5, 0.5), 0.0).r);
}
