/* The ideal controller's feed-forward loops in C: MuJoCo's calls per sample of
 * evopolctl/sim/feedforward.py (InverseDynamics._solve and load_shares), without a Python
 * iteration, a binding's argument checks or the GIL around each call.
 *
 * The same calls on the same inputs as the Python loops, so the results are the same to the
 * bit; tests/sim/test_executor.py holds the two to each other. One difference: a MuJoCo error
 * (mju_error) inside these loops ends the process, as it would in any C program, where the
 * bindings' calls raise it as a Python exception; the inputs are the planned motion of a
 * model that MuJoCo loaded, on which mj_inverse and mj_kinematics raise none.
 *
 * As in _closed_loop.c, nothing here includes MuJoCo's headers: MuJoCo's functions come as
 * pointers and every array (views into the data included) as a pointer handed over from
 * Python, so the library does not depend on the layout of mjModel / mjData of any MuJoCo
 * version.
 *
 * Built as a Python extension module (setup.py) only so that pip compiles it; Python reaches the
 * functions through ctypes, which lets go of the GIL while they run.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <string.h>

typedef void (*stage_fn)(const void *m, void *d);
typedef void (*jac_fn)(const void *m, const void *d, double *jacp, double *jacr, const double *point, int body);

/* The data's arrays that the loops write and read (views), and the calls they make.
 * Mirrored by feedforward._Data (ctypes); keep the two in the same order. */
typedef struct {
    const void *model;
    void *data;
    stage_fn mj_inverse, mj_kinematics;
    jac_fn mj_jac;
    int nq, nv, nsite;
    double *qpos, *qvel, *qacc;
    const double *qfrc_inverse, *site_xpos;
} Data;

/* Rows [0, n) of a planned motion: the joint torques of mj_inverse, the Jacobian at the
 * sample's point Q (any body: only the free joint's columns are used) and, where a foot
 * supports, the foot's at its sole point. jac_feet's rows of feet that do not support are left
 * as they are (zeros). Shapes: qpos (n, nq), qvel and qacc (n, nv), q_point (n, 3), soles
 * (n, 2, 3), supports (n, 2), qfrc (n, nv), jac_q (n, 2, 3, nv), jac_feet (n, 2, 2, 3, nv). */
void inverse_rows(const Data *c, long n, const double *qpos, const double *qvel, const double *qacc,
                  const double *q_point, const double *soles, const unsigned char *supports, int left_body,
                  int right_body, double *qfrc, double *jac_q, double *jac_feet) {
    int nq = c->nq, nv = c->nv, bodies[2] = {left_body, right_body};
    for (long i = 0; i < n; i++) {
        memcpy(c->qpos, qpos + i * nq, sizeof(double) * nq);
        memcpy(c->qvel, qvel + i * nv, sizeof(double) * nv);
        memcpy(c->qacc, qacc + i * nv, sizeof(double) * nv);
        c->mj_inverse(c->model, c->data);
        memcpy(qfrc + i * nv, c->qfrc_inverse, sizeof(double) * nv);
        double *jq = jac_q + i * 6 * nv;
        c->mj_jac(c->model, c->data, jq, jq + 3 * nv, q_point + 3 * i, bodies[0]);
        for (int k = 0; k < 2; k++) {
            if (!supports[2 * i + k]) continue;
            double *jf = jac_feet + (i * 2 + k) * 6 * nv;
            c->mj_jac(c->model, c->data, jf, jf + 3 * nv, soles + (i * 2 + k) * 3, bodies[k]);
        }
    }
}

/* The sites' world positions of every configuration: site_xpos (n, nsite, 3) of qpos (n, nq). */
void site_positions(const Data *c, long n, const double *qpos, double *site_xpos) {
    int nq = c->nq, size = 3 * c->nsite;
    for (long i = 0; i < n; i++) {
        memcpy(c->qpos, qpos + i * nq, sizeof(double) * nq);
        c->mj_kinematics(c->model, c->data);
        memcpy(site_xpos + i * size, c->site_xpos, sizeof(double) * size);
    }
}

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_feedforward",
                                    "The ideal controller's feed-forward loops in C (through ctypes).", -1, NULL};

PyMODINIT_FUNC PyInit__feedforward(void) { return PyModule_Create(&module); }
