/* The walking planner's inner evaluation in C: both legs' inverse kinematics (upright waist,
 * flat feet) and the whole-body centre of mass of evopolctl/gait/body.py, one sample at a time.
 *
 * It is the same arithmetic as ik.leg_trig (without rotations) and body._com_of, operation for
 * operation and in the same order, so its results are the same to the bit (built with
 * -ffp-contract=off: a fused multiply-add would round differently). tests/gait/test_body.py
 * holds the two to each other. numpy evaluates each of those lines over all samples, with a
 * temporary array per operation; here each sample stays in registers.
 *
 * Built as a Python extension module (setup.py) only so that pip compiles it; Python reaches the
 * function through ctypes.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

/* Mirrored by body._LegCom (ctypes); keep the two in the same order. */
typedef struct {
    double thigh, shank, thigh2, shank2, knee_den, d_max, d_min, ankle_to_sole;
    double hip_y[2];        /* the hip's lateral offset from the waist, left then right, m */
    double terms[7][3][2];  /* body._leg_moment_terms */
    double moment[3];       /* the waist's loads' mass moment, kg m */
    double total_mass;
    int axis[6];            /* each joint's axis (0 x, 1 y, 2 z), ik.leg_chain */
} Body;

/* One leg: the cosines and sines of its six joints (ik.leg_trig's formulas). 0 where the pose is
 * out of reach (Python then repeats the sample in numpy, which names it). */
static int leg(const Body *b, int k, const double *w, const double *f, double *c, double *s) {
    double hx = w[0] + 0.0, hy = w[1] + b->hip_y[k], hz = w[2] + 0.0;
    double rx = hx - (f[0] + 0.0), ry = hy - (f[1] + 0.0), rz = hz - (f[2] + b->ankle_to_sole);
    double d = sqrt(rx * rx + ry * ry + rz * rz);
    if (d > b->d_max || d < b->d_min) return 0;
    double ck = (d * d - b->thigh2 - b->shank2) / b->knee_den;
    ck = ck < -1.0 ? -1.0 : (ck > 1.0 ? 1.0 : ck);
    double sk = sqrt(1.0 - ck * ck);
    double vx = -b->thigh * sk, vz = b->thigh * ck + b->shank;
    double sr = ry / vz;
    if (fabs(sr) > 1.0) return 0;
    double cr = sqrt(1.0 - sr * sr);
    double vzc = vz * cr;
    double norm = sqrt((vx * vx + vzc * vzc) * (rx * rx + rz * rz));
    double cp = (vzc * rz + vx * rx) / norm, sp = (vx * rz - vzc * rx) / norm;
    double m10 = sr * sk, m11 = cr, m12 = sr * ck;
    double m02 = -cp * sk - sp * cr * ck, m22 = -sp * sk + cp * cr * ck;
    double roll_cos = sqrt(m10 * m10 + m11 * m11);
    double pitch_norm = sqrt(m02 * m02 + m22 * m22);
    double roll_norm = sqrt(roll_cos * roll_cos + m12 * m12);
    c[0] = m22 / pitch_norm; s[0] = m02 / pitch_norm;
    c[1] = roll_cos / roll_norm; s[1] = -m12 / roll_norm;
    c[2] = m11 / roll_cos; s[2] = m10 / roll_cos;
    c[3] = ck; s[3] = sk;
    c[4] = cr; s[4] = sr;
    c[5] = cp; s[5] = sp;
    return 1;
}

/* The whole-body CoM of n samples and both legs' trig, joint-major: cos[k][l][i] for leg k,
 * joint l, sample i (shape (2, 6, n)), as body._com_of reads them. Returns -1, or the first
 * sample whose pose is out of reach. */
long leg_com(const Body *b, long n, const double *waist, const double *foot_left, const double *foot_right,
             double *com, double *cos_out, double *sin_out) {
    static const int pair[3][2] = {{1, 2}, {2, 0}, {0, 1}};
    for (long i = 0; i < n; i++) {
        const double *w = waist + 3 * i;
        double moment[3] = {b->moment[0], b->moment[1], b->moment[2]};
        for (int k = 0; k < 2; k++) {
            double c[6], s[6];
            if (!leg(b, k, w, (k == 0 ? foot_left : foot_right) + 3 * i, c, s)) return i;
            double v[3] = {b->terms[6][0][k], b->terms[6][1][k], b->terms[6][2][k]};
            for (int l = 5; l >= 0; l--) {
                int p = pair[b->axis[l]][0], q = pair[b->axis[l]][1];
                double vp = c[l] * v[p] - s[l] * v[q], vq = s[l] * v[p] + c[l] * v[q];
                v[p] = vp; v[q] = vq;
                for (int a = 0; a < 3; a++) v[a] = v[a] + b->terms[l][a][k];
            }
            for (int a = 0; a < 3; a++) moment[a] = moment[a] + v[a];
            for (int l = 0; l < 6; l++) {
                cos_out[(k * 6 + l) * n + i] = c[l];
                sin_out[(k * 6 + l) * n + i] = s[l];
            }
        }
        for (int a = 0; a < 3; a++) com[3 * i + a] = w[a] + moment[a] / b->total_mass;
    }
    return -1;
}

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_leg_com",
                                    "The walking planner's leg IK and whole-body CoM in C (through ctypes).", -1, NULL};

PyMODINIT_FUNC PyInit__leg_com(void) { return PyModule_Create(&module); }
