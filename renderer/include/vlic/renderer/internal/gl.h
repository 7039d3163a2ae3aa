// The one place that includes the GL headers. GLVND's libOpenGL exports every core
// entry point up to 4.6, so prototypes are enough; no loader is needed.
#pragma once

#define GL_GLEXT_PROTOTYPES 1
#include <GL/glcorearb.h>
