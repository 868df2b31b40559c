/* The coman controller's per-step work in C: the balance stabilizer and the drives'
 * load-dependent friction of evopolctl/sim/controller.py, run as MuJoCo's mjcb_control so that
 * mujoco.rollout steps the closed loop without Python (and without the GIL).
 *
 * It is the same algorithm as controller.Stabilizer.period and LoadFriction.period, line for
 * line; tests/sim/test_closed_loop.py holds the two to each other. Nothing here includes
 * MuJoCo's headers: every array is a pointer handed over from Python (views into the model and
 * the data) and mj_jac comes as a function pointer, so the library does not depend on the
 * layout of mjModel / mjData of any MuJoCo version.
 *
 * Built as a Python extension module (setup.py) only so that pip compiles it; Python reaches the
 * functions through ctypes.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

typedef void (*jac_fn)(const void *m, const void *d, double *jacp, double *jacr, const double *point, int body);

/* Mirrored by controller._Context (ctypes); keep the two in the same order. */
typedef struct {
    const void *model;      /* the mjModel this context drives; other models pass through */
    jac_fn mj_jac;
    long step;              /* simulation steps since the rollout's start */
    int tick;               /* steps per controller period */
    int nu, nv;
    double *ctrl;           /* views into the data */
    const double *qpos, *qvel, *com, *sole_left, *sole_right, *actuator_force;
    /* stabilizer (off when shares is NULL) */
    const double *shares, *plan_rel, *plan_rate, *omega;  /* (m, 2), (m, 2), (m, 2), (m,) */
    int left_body, right_body;
    double period, dcm_gain, com_damping, attitude_gain, attitude_damping, rate_alpha, gear;
    int n_motor;
    const int *motor_dof, *ctrl_ff;
    const double *coulomb, *band;  /* friction compensation (off when coulomb is NULL) */
    int n_sea;
    const int *spring_qpos, *sea_ctrl_pos;
    double deflection_alpha, deflection_gain;  /* measured spring compensation (off when alpha <= 0) */
    /* load-dependent friction (off when mu <= 0) */
    double mu;
    double *frictionloss;   /* the model's dof_frictionloss (a view) */
    const double *friction_base, *actuator_gear;
    const int *friction_dof, *friction_actuator;
    int n_friction;
    /* state and scratch */
    double *correction;     /* (nu,): added to the inputs until the next period */
    double *deflection;     /* (n_sea,) */
    double *jac;            /* (6, nv) */
    double *tau;            /* (nv,) */
    double rate[2], previous[2];
    int has_previous;
} Context;

static Context *current = NULL;

void closed_loop_set(Context *context) { current = context; }

static void stabilize(Context *c, const void *d, long j) {
    double *corr = c->correction;
    if (c->deflection_alpha > 0.0) {
        for (int i = 0; i < c->n_sea; i++) {
            c->deflection[i] += c->deflection_alpha * (c->qpos[c->spring_qpos[i]] - c->deflection[i]);
            corr[c->sea_ctrl_pos[i]] = -c->gear * c->deflection_gain * c->deflection[i];
        }
    }
    double a_left = c->shares[2 * j], a_right = c->shares[2 * j + 1];
    const double *com = c->com, *left = c->sole_left, *right = c->sole_right;
    double rel_x = com[0] - a_left * left[0] - a_right * right[0];
    double rel_y = com[1] - a_left * left[1] - a_right * right[1];
    double plan_x = c->plan_rel[2 * j], plan_y = c->plan_rel[2 * j + 1];
    double plan_vx = c->plan_rate[2 * j], plan_vy = c->plan_rate[2 * j + 1];
    if (!c->has_previous) {
        c->rate[0] = plan_vx;
        c->rate[1] = plan_vy;
    } else {
        double k = c->rate_alpha / c->period;
        c->rate[0] += k * (rel_x - c->previous[0]) - c->rate_alpha * c->rate[0];
        c->rate[1] += k * (rel_y - c->previous[1]) - c->rate_alpha * c->rate[1];
    }
    c->previous[0] = rel_x;
    c->previous[1] = rel_y;
    c->has_previous = 1;
    double ex_v = c->rate[0] - plan_vx, ey_v = c->rate[1] - plan_vy, omega = c->omega[j];
    double w[6] = {0.0};
    w[0] = -c->dcm_gain * (rel_x - plan_x + ex_v / omega) - c->com_damping * ex_v;
    w[1] = -c->dcm_gain * (rel_y - plan_y + ey_v / omega) - c->com_damping * ey_v;
    double qw = c->qpos[3], qx = c->qpos[4], qy = c->qpos[5], qz = c->qpos[6];
    double roll = atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy));
    double s = 2.0 * (qw * qy - qz * qx);
    double pitch = asin(s < -1.0 ? -1.0 : (s > 1.0 ? 1.0 : s));
    w[3] = -c->attitude_gain * roll - c->attitude_damping * c->qvel[3];
    w[4] = -c->attitude_gain * pitch - c->attitude_damping * c->qvel[4];
    int nv = c->nv;
    memset(c->tau, 0, sizeof(double) * nv);
    double shares[2] = {a_left, a_right};
    int bodies[2] = {c->left_body, c->right_body};
    for (int f = 0; f < 2; f++) {
        if (shares[f] <= 0.0) continue;
        /* at the CoM, as a point of the foot (controller.Stabilizer.period says why) */
        c->mj_jac(c->model, d, c->jac, c->jac + 3 * nv, com, bodies[f]);
        for (int v = 0; v < nv; v++) {
            double t = 0.0;
            for (int r = 0; r < 6; r++) t += w[r] * c->jac[r * nv + v];
            c->tau[v] += shares[f] * t;
        }
    }
    for (int i = 0; i < c->n_motor; i++) {
        double drive = -c->tau[c->motor_dof[i]];
        if (c->coulomb) drive += c->coulomb[i] * tanh(c->qvel[c->motor_dof[i]] / c->band[i]);
        corr[c->ctrl_ff[i]] = drive / c->gear;
    }
}

static void load_friction(Context *c) {
    for (int i = 0; i < c->n_friction; i++)
        c->frictionloss[c->friction_dof[i]] =
            c->friction_base[i] + c->mu * fabs(c->actuator_force[c->friction_actuator[i]] * c->actuator_gear[i]);
}

/* mjcb_control: once a step, after the position and velocity stages, before actuation. */
void closed_loop_control(const void *m, void *d) {
    Context *c = current;
    if (c == NULL || m != c->model) return;
    if (c->step % c->tick == 0) {
        long j = c->step / c->tick;
        memset(c->correction, 0, sizeof(double) * c->nu);
        if (c->shares) stabilize(c, d, j);
        if (c->mu > 0.0) load_friction(c);
    }
    for (int i = 0; i < c->nu; i++) c->ctrl[i] += c->correction[i];
    c->step++;
}

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_closed_loop",
                                    "The coman controller's per-step work in C (through ctypes).", -1, NULL};

PyMODINIT_FUNC PyInit__closed_loop(void) { return PyModule_Create(&module); }
