// The OpenVDB transform of a dense volume's placement: index (i, j, k) at the voxel centre
// origin + (i + 0.5) * spacing. Internal to the scene module.
#pragma once

#include "vlic/flow/volume.h"

#include <openvdb/openvdb.h>

namespace vlic::scene::internal {

inline openvdb::math::Transform::Ptr voxel_centre_transform(const flow::Placement& pl) {
  const openvdb::Vec3d spacing(pl.spacing.x, pl.spacing.y, pl.spacing.z);
  const openvdb::Vec3d shift = openvdb::Vec3d(pl.origin.x, pl.origin.y, pl.origin.z) + 0.5 * spacing;
  openvdb::math::Mat4d xf = openvdb::math::Mat4d::identity();
  xf.preScale(spacing);
  xf.postTranslate(shift);
  return openvdb::math::Transform::createLinearTransform(xf);
}

}  // namespace vlic::scene::internal
