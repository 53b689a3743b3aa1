// Damped least-squares EE tracking with a velocity damper against the closest obstacle, as
// an oacfw remote controller (sdk/cpp/include/oacfw/remote.hpp).  Its Python statement,
// dls_damper.py next to this file, is the same law: tests/test_remote_cpp.py runs this
// binary on a DRDO episode and compares every command with it (1e-12 rad/s).
//
// The robot model stays on oacfw's side: the controller asks for the feature "kinematics"
// and gets the EE pose and Jacobian, eq. (2)'s bounds and, per obstacle, the closest point
// on the robot, its normal and point Jacobian (what a lab's own stack would hand it).
//
//   (1) xd = [v_ref + Kp (p_ref - p) ; w_ref + Ko log3(R_ref R^T)]            (m rows)
//   (2) w = sqrt(det(J J^T)),  alpha = mu(w) + eps,
//       mu(w) = lambda0 (1 - w/w0)^2 for w < w0, else 0                  (paper eq. 11)
//   (3) qd0 = J^T (J J^T + alpha I)^-1 xd                  (damped least squares)
//   (4) closest visible obstacle i (smallest d_i); when d < d_infl, the damper
//       g qd <= b,  g = n^T J_p (1x7),  b = xi (d - d_s)/(d_infl - d_s) + n . v_o
//       (Faverjon & Tournassoud 1987) is enforced by the least-norm correction
//       qd = qd0 - max(0, g qd0 - b) g^T / |g|^2                  (if |g|^2 > 1e-6)
//   (5) qd = clip(qd, qd_lower, qd_upper)                                  (eq. 2)
#include <oacfw/remote.hpp>

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>

namespace {

using Mat3 = Eigen::Matrix3d;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec7 = Eigen::Matrix<double, 7, 1>;

/// log3 of a rotation matrix: the rotation vector (theta < 1e-8: its first-order form)
Eigen::Vector3d log3(const Mat3& R) {
  const double c = std::clamp((R.trace() - 1.0) / 2.0, -1.0, 1.0);
  const double theta = std::acos(c);
  const Eigen::Vector3d v(R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1));
  if (theta < 1e-8) return 0.5 * v;
  return (theta / (2.0 * std::sin(theta))) * v;
}

class DlsDamper : public oacfw::remote::Controller {
 public:
  DlsDamper(const nlohmann::json& p, double)
      : xi_(p.value("xi", 1.0)), d_infl_(p.value("d_i", 0.3)), d_s_(p.value("d_s", 0.05)),
        lambda0_(p.value("lambda0", 0.1)), w0_(p.value("w0", 1e-3)),
        eps_(p.value("regularization", 1e-6)) {
    if (!(d_s_ < d_infl_)) throw std::invalid_argument("need d_s < d_i [m]");
  }
  std::string name() const override { return "dls_damper_cpp"; }
  std::string version() const override { return "1.0"; }
  bool wants_kinematics() const override { return true; }
  int reset(const oacfw::remote::ResetInput&) override { return 1; }

  void step(const oacfw::remote::StepInput& in, oacfw::remote::Command& out) override {
    const int m = in.task_dim;
    Eigen::Map<const Eigen::Vector3d> p(in.ee_position), p_ref(in.ref_position);
    Eigen::Map<const Eigen::Vector3d> v_ref(in.ref_linear_velocity), w_ref(in.ref_angular_velocity);
    Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(in.ee_rotation), R_ref(in.ref_rotation);
    Eigen::Map<const Eigen::Matrix<double, 6, 7, Eigen::RowMajor>> J6(in.ee_jacobian);
    // (1)
    Eigen::VectorXd xd(m);
    xd.head<3>() = v_ref + in.position_gain * (p_ref - p);
    if (m == 6) xd.tail<3>() = w_ref + in.orientation_gain * log3(R_ref * R.transpose());
    const RowMat J = J6.topRows(m);
    // (2)
    const Eigen::MatrixXd JJt = J * J.transpose();
    const double w = std::sqrt(std::max(JJt.determinant(), 0.0));
    const double mu = w < w0_ ? lambda0_ * (1.0 - w / w0_) * (1.0 - w / w0_) : 0.0;
    const Eigen::MatrixXd A = JJt + (mu + eps_) * Eigen::MatrixXd::Identity(m, m);
    // (3)
    Vec7 qd = J.transpose() * A.llt().solve(xd);
    // (4)
    int best = -1;
    for (int i = 0; i < in.n_obstacles; ++i)
      if (in.obs_visible[i] != 0.0 && in.closest_link[i] >= 0 &&
          (best < 0 || in.closest_distance[i] < in.closest_distance[best]))
        best = i;
    auto& cp = out.points[0];
    if (best >= 0 && in.closest_distance[best] < d_infl_) {
      const double d = in.closest_distance[best];
      Eigen::Map<const Eigen::Vector3d> n(in.closest_normal + 3 * best), vo(in.obs_velocity + 3 * best);
      Eigen::Map<const Eigen::Matrix<double, 3, 7, Eigen::RowMajor>> Jp(in.closest_jacobian + 21 * best);
      const Eigen::Matrix<double, 1, 7> g = n.transpose() * Jp;
      const double along = vo.allFinite() ? n.dot(vo) : 0.0;
      const double b = xi_ * (d - d_s_) / (d_infl_ - d_s_) + along;
      const double gg = g.squaredNorm(), excess = g.dot(qd) - b;
      const bool act = excess > 0.0 && gg > 1e-6;
      if (act) qd -= (excess / gg) * g.transpose();
      out.n_rows = 1;
      out.n_rows_active = act ? 1 : 0;
      cp.link = static_cast<int>(in.closest_link[best]);
      for (int a = 0; a < 3; ++a) {
        cp.position[a] = in.closest_point[3 * best + a];
        cp.direction[a] = -n[a];
      }
      cp.magnitude = -b;
      cp.distance = d;
      cp.obstacle = best;
      cp.active = act;
    }
    // (5)
    for (int j = 0; j < 7; ++j) {
      out.qd[j] = std::min(std::max(qd[j], in.qd_lower[j]), in.qd_upper[j]);
      out.bounds_active[j] = out.qd[j] != qd[j];
    }
  }

 private:
  double xi_, d_infl_, d_s_, lambda0_, w0_, eps_;
};

}  // namespace

int main(int argc, char** argv) {
  return oacfw::remote::serve(oacfw::remote::endpoint_from(argc, argv),
                              [](const nlohmann::json& params, double dt) {
                                return std::make_unique<DlsDamper>(params, dt);
                              });
}
