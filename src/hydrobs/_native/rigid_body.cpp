// The rigid-body calls of hydrobs's compiled kernels: Pinocchio's aba and
// computeRNEADerivatives on a copy of a pin.Model, behind a C interface that numba calls
// directly (hydrobs._native). Built once per machine by hydrobs._native.build(); see there.
//
// The model is rebuilt joint by joint from the Python model's own numbers (joint kind and
// axis, placement, body inertia, armature, gravity); hydrobs._native checks the copy against
// pin.aba and pin.computeRNEADerivatives bit for bit before any kernel uses it.
// Arrays are contiguous doubles; matrices (n x n) are written row-major.
#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>

#include <string>

namespace {

struct Body {
  pinocchio::Model model;
  pinocchio::Data* data = nullptr;
  Eigen::VectorXd q, v, w;  // input buffers (nq, nv, nv)
};

// joint kinds, in the order of hydrobs._native.JOINT_KINDS
pinocchio::JointModel joint_of_kind(int kind, const double* axis) {
  using namespace pinocchio;
  const Eigen::Vector3d ax(axis[0], axis[1], axis[2]);
  switch (kind) {
    case 0: return JointModelRX();
    case 1: return JointModelRY();
    case 2: return JointModelRZ();
    case 3: return JointModelRevoluteUnaligned(ax);
    case 4: return JointModelPX();
    case 5: return JointModelPY();
    case 6: return JointModelPZ();
    case 7: return JointModelPrismaticUnaligned(ax);
    default: return JointModelRX();
  }
}

}  // namespace

// the argument types of the library's explicit instantiations (PINOCCHIO_ENABLE_TEMPLATE_
// INSTANTIATION): calls with them use libpinocchio_default's compiled algorithms (the ones the
// Python bindings call) instead of instantiating them here, which is most of the build time
using ConstRef = Eigen::Ref<const Eigen::VectorXd>;
using RowRef = Eigen::Ref<pinocchio::Data::RowMatrixXs>;
using MatRef = Eigen::Ref<pinocchio::Data::MatrixXs>;

extern "C" {

void* hb_rb_new() { return new Body(); }

void hb_rb_free(void* h) {
  Body* b = static_cast<Body*>(h);
  delete b->data;
  delete b;
}

// Adds a joint under `parent` with placement (R row-major 9, p 3); returns its index, or -1
// for an unknown kind.
int hb_rb_add_joint(void* h, int parent, int kind, const double* axis, const double* placement) {
  if (kind < 0 || kind > 7) return -1;
  Body* b = static_cast<Body*>(h);
  Eigen::Matrix3d R;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) R(i, j) = placement[3 * i + j];
  const Eigen::Vector3d p(placement[9], placement[10], placement[11]);
  const std::string name = "j" + std::to_string(b->model.njoints);
  return static_cast<int>(
    b->model.addJoint(parent, joint_of_kind(kind, axis), pinocchio::SE3(R, p), name));
}

// Sets the inertia of joint `j` (mass, lever 3, the 6 entries of Symmetric3's storage) and
// the model's armature (nv) and gravity (linear 3) once every joint is there; creates Data.
void hb_rb_set_inertia(void* h, int j, double mass, const double* lever, const double* sym6) {
  Body* b = static_cast<Body*>(h);
  Eigen::Matrix<double, 6, 1> s;
  for (int i = 0; i < 6; ++i) s[i] = sym6[i];
  b->model.inertias[j] = pinocchio::Inertia(mass, Eigen::Vector3d(lever[0], lever[1], lever[2]),
                                            pinocchio::Symmetric3(s));
}

void hb_rb_finish(void* h, const double* armature, const double* gravity) {
  Body* b = static_cast<Body*>(h);
  for (int i = 0; i < b->model.nv; ++i) b->model.armature[i] = armature[i];
  b->model.gravity.linear(Eigen::Vector3d(gravity[0], gravity[1], gravity[2]));
  delete b->data;
  b->data = new pinocchio::Data(b->model);
  b->q.setZero(b->model.nq);
  b->v.setZero(b->model.nv);
  b->w.setZero(b->model.nv);
}

int hb_rb_nv(void* h) { return static_cast<Body*>(h)->model.nv; }

}  // extern "C"

namespace {

// copies the inputs (q, v, and tau or a) into the body's buffers
Body* load(void* h, const double* q, const double* v, const double* w) {
  Body* b = static_cast<Body*>(h);
  for (int i = 0; i < b->model.nq; ++i) b->q[i] = q[i];
  for (int i = 0; i < b->model.nv; ++i) {
    b->v[i] = v[i];
    b->w[i] = w[i];
  }
  return b;
}

}  // namespace

extern "C" {

// ddq = aba(q, v, tau)
void hb_rb_aba(void* h, const double* q, const double* v, const double* tau, double* ddq) {
  Body* b = load(h, q, v, tau);
  const int n = b->model.nv;
  pinocchio::aba(b->model, *b->data, ConstRef(b->q), ConstRef(b->v), ConstRef(b->w),
                 pinocchio::Convention::LOCAL);
  for (int i = 0; i < n; ++i) ddq[i] = b->data->ddq[i];
}

// computeRNEADerivatives(q, v, a): tau (n), dtau/dq, dtau/dv and M (n x n, row-major; M with
// its lower triangle copied from the upper one, as pin.computeRNEADerivatives returns it)
void hb_rb_rnea_derivatives(void* h, const double* q, const double* v, const double* a,
                            double* tau, double* dtau_dq, double* dtau_dv, double* M) {
  Body* b = load(h, q, v, a);
  const int n = b->model.nv;
  pinocchio::Data& d = *b->data;
  pinocchio::computeRNEADerivatives(b->model, d, ConstRef(b->q), ConstRef(b->v), ConstRef(b->w),
                                    RowRef(d.dtau_dq), RowRef(d.dtau_dv), MatRef(d.M));
  for (int i = 0; i < n; ++i) {
    tau[i] = d.tau[i];
    for (int j = 0; j < n; ++j) {
      dtau_dq[n * i + j] = d.dtau_dq(i, j);
      dtau_dv[n * i + j] = d.dtau_dv(i, j);
      M[n * i + j] = j >= i ? d.M(i, j) : d.M(j, i);
    }
  }
}

}  // extern "C"
