// vlic-reader: the contained child of the VDB and mesh readers (scene/internal/contained.h).
// A scene load starts it for every VDB or mesh file, beside its own executable, so that
// a file that crashes or hangs a parser ends this process, not the server.
#include "vlic/scene/internal/contained.h"

int main(int argc, char** argv) {
  return vlic::scene::internal::contained_reader_main(argc, argv);
}
