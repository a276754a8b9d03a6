// Pinocchio's dynamics kernels behind a C interface, for benches/pinocchio.rs: that bench
// loads this library and times these kernels and avservo's in the same process, on the same
// chain and the same states. Build it with benches/pinocchio/build.sh (header-only Pinocchio
// from the `pin` wheel, Eigen 3.4).
//
// A chain is handed over as avservo stores it: per joint the origin (rotation, row-major, and
// translation in the parent's frame), the unit axis, the 10 standard parameters about the
// link frame's origin [m, m c, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] and the armature. An axis
// equal to x, y or z becomes Pinocchio's specialised joint (as its URDF parser does).

#include <chrono>
#include <cstring>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#include <pinocchio/algorithm/rnea.hpp>

namespace pin = pinocchio;

struct Bench {
  pin::Model model;
  pin::Data *data = nullptr;
};

extern "C" {

void *avs_pin_new(int n, const double *origins, const double *axes, const double *params,
                  const double *armature, const double *gravity) {
  auto *b = new Bench();
  pin::Model &m = b->model;
  pin::JointIndex parent = 0;
  for (int i = 0; i < n; ++i) {
    const double *o = origins + 12 * i;
    Eigen::Matrix3d r;
    r << o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], o[8];
    const pin::SE3 placement(r, Eigen::Vector3d(o[9], o[10], o[11]));
    const Eigen::Vector3d a(axes[3 * i], axes[3 * i + 1], axes[3 * i + 2]);
    const std::string name = "joint" + std::to_string(i);
    pin::JointIndex id;
    if (a == Eigen::Vector3d::UnitX())
      id = m.addJoint(parent, pin::JointModelRX(), placement, name);
    else if (a == Eigen::Vector3d::UnitY())
      id = m.addJoint(parent, pin::JointModelRY(), placement, name);
    else if (a == Eigen::Vector3d::UnitZ())
      id = m.addJoint(parent, pin::JointModelRZ(), placement, name);
    else
      id = m.addJoint(parent, pin::JointModelRevoluteUnaligned(a), placement, name);
    Eigen::Matrix<double, 10, 1> pi;
    for (int k = 0; k < 10; ++k) pi[k] = params[10 * i + k];
    m.appendBodyToJoint(id, pin::Inertia::FromDynamicParameters(pi), pin::SE3::Identity());
    parent = id;
  }
  for (int i = 0; i < n; ++i) m.armature[i] = armature[i];
  m.gravity.linear(Eigen::Vector3d(gravity[0], gravity[1], gravity[2]));
  b->data = new pin::Data(m);
  return b;
}

void avs_pin_free(void *h) {
  auto *b = static_cast<Bench *>(h);
  delete b->data;
  delete b;
}

// Runs kernel `k` `iters` times, alternating the configuration between q0 and q1 (so every
// call computes its sines; call `it` runs at q1 for an even `it`), and returns the nanoseconds
// per call; the result of the last call goes to `out`:
// 0 crba (M, upper triangle as Pinocchio fills it; `out` gets the full n x n, column-major),
// 1 aba (qdd from q, v, tau), 2 rnea (tau from q, v, a),
// 3 computeJointTorqueRegressor (n x 10 n, column-major).
double avs_pin_time(void *h, int k, const double *q0, const double *q1, const double *v,
                    const double *x, long iters, double *out) {
  auto *b = static_cast<Bench *>(h);
  const pin::Model &m = b->model;
  pin::Data &d = *b->data;
  const int n = m.nv;
  const Eigen::Map<const Eigen::VectorXd> qa(q0, n), qb(q1, n), vv(v, n), xv(x, n);
  const Eigen::VectorXd qs[2] = {qa, qb};
  double sink = 0.0;
  const auto t0 = std::chrono::steady_clock::now();
  for (long it = 0; it < iters; ++it) {
    const Eigen::VectorXd &q = qs[(it + 1) & 1];
    switch (k) {
    case 0:
      sink += pin::crba(m, d, q)(0, n - 1);
      break;
    case 1:
      sink += pin::aba(m, d, q, vv, xv)[0];
      break;
    case 2:
      sink += pin::rnea(m, d, q, vv, xv)[0];
      break;
    case 3:
      sink += pin::computeJointTorqueRegressor(m, d, q, vv, xv)(0, 0);
      break;
    default:
      return -1.0;
    }
  }
  const auto t1 = std::chrono::steady_clock::now();
  asm volatile("" : : "r"(&sink) : "memory");
  switch (k) {
  case 0: {
    Eigen::MatrixXd full = d.M;
    full.triangularView<Eigen::StrictlyLower>() = full.transpose().triangularView<Eigen::StrictlyLower>();
    std::memcpy(out, full.data(), sizeof(double) * n * n);
    break;
  }
  case 1:
    std::memcpy(out, d.ddq.data(), sizeof(double) * n);
    break;
  case 2:
    std::memcpy(out, d.tau.data(), sizeof(double) * n);
    break;
  case 3:
    std::memcpy(out, d.jointTorqueRegressor.data(), sizeof(double) * n * 10 * n);
    break;
  }
  return std::chrono::duration<double, std::nano>(t1 - t0).count() / double(iters);
}
}
