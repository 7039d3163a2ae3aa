// Mesa's llvmpipe takes its render targets, stencil buffers and textures from malloc. In
// 4 KiB pages their speed here switched between two modes from run to run (stencil
// clipping of a 128^3 volume 1x or 3.5x the unclipped slicer); with glibc's malloc asking
// for transparent huge pages (GLIBC_TUNABLES=glibc.malloc.hugetlb=1, glibc >= 2.35; the
// kernel's THP mode "madvise" is enough) it stays in the fast one. The programs that
// render (vlic-server, the render and animation benchmarks) call this first thing.
#pragma once

namespace vlic::renderer {

/// Starts the process again (execv of /proc/self/exe with `argv`) with
/// glibc.malloc.hugetlb=1 added to GLIBC_TUNABLES, which glibc reads at start-up only;
/// VLIC_MALLOC_AS_IS=1 goes with it so that it happens once. Returns without a restart
/// when GLIBC_TUNABLES names the tunable already, when VLIC_MALLOC_AS_IS is set to anything
/// non-empty (valgrind needs it: its children are not traced by default), or when execv
/// fails (the environment then is as it was). Call before any thread starts.
void restart_with_huge_page_malloc(char** argv);

}  // namespace vlic::renderer
