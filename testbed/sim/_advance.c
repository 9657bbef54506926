/* testbed.sim._kernels, part 2 (included by _kernels.c: one translation unit, so that the physics steps
 * here run the kernels' own static maths, ``wheel_math``): ``Stepper.advance``, many physics steps of
 * ``Simulator.step`` without returning to Python, through Bullet's C client API.
 *
 * How: the extension is also a PyBullet server plugin (``initPlugin_llt_testbed`` and the two other
 * functions Bullet's plugin manager requires). ``Simulator`` loads it into its own client with
 * ``pybullet.loadPlugin(<this extension's file>, "_llt_testbed")``; dlopen of the already-imported
 * extension returns the same handle, so the plugin's functions run in this module's static state:
 * ``executePluginCommand`` (sent by the Simulator with a token) leaves there the plugin's client handle (a
 * ``PhysicsDirect`` on the Simulator's physics server), which ``plugin_client(token)`` hands to Python
 * (``tests/sim/test_advance.py`` checks that it does). The client functions are found
 * by ``bind_bullet(pybullet.__file__)``: dlopen(RTLD_NOLOAD) of the loaded pybullet module, which exports
 * Bullet's C API, and dlsym. Their declarations: ``_bullet_api.h`` (taken from Bullet, zlib licence).
 *
 * What a step does here is what ``Simulator.step`` does with the compiled kernels (spring or Bullet
 * contact, tyre model on), command for command: one actual-state request (link velocities and forward
 * kinematics on: the joint states, the wheel and trailer link states and the base position and velocity
 * of one round trip, the values ``getJointStates``, ``getLinkStates``, ``getBasePositionAndOrientation``
 * and ``getBaseVelocity`` return), with Bullet contact the contact points of the last step, the wheel
 * maths (``wheel_math``), the kingpin load and the fifth-wheel coupling (``Simulator._fifth_wheel_torque``
 * with ``testbed.vehicle.suspension.fifth_wheel_roll_torque_nm``, the same operations in the same order),
 * one external-force command per wheel in contact (several forces in one command overwrite each other:
 * ``b3ApplyExternalForce`` of this Bullet writes the k-th force's components from element k, not 3 k), the three
 * housing-reaction torques, one TORQUE_CONTROL command for the spin, roll and fifth-wheel joints, the
 * aerodynamic drag (``Simulator._apply_drag``), and one step command. The steering motor is set by
 * Python once per call (a position motor persists); velocity motors (brakes) are never touched here.
 *
 * A step whose state is not finite, or whose contacts include a link that is not a wheel, is not made:
 * ``advance`` stops before it and returns its code, and ``Simulator.advance`` makes that step in Python,
 * which raises the same error as ``Simulator.step``.
 */
#include <dlfcn.h>

#include "_bullet_api.h"

static struct {
    b3RequestActualStateCommandInit_t state_init;
    b3RequestActualStateCommandComputeLinkVelocity_t state_vel;
    b3RequestActualStateCommandComputeForwardKinematics_t state_fk;
    b3SubmitClientCommandAndWaitStatus_t submit;
    b3GetStatusType_t status_type;
    b3GetStatusActualState_t actual_state;
    b3GetLinkState_t link_state;
    b3ApplyExternalForceCommandInit_t force_init;
    b3ApplyExternalForce_t force;
    b3ApplyExternalTorque_t torque;
    b3JointControlCommandInit2_t joint_init;
    b3JointControlSetDesiredForceTorque_t joint_torque;
    b3InitStepSimulationCommand_t step_init;
    b3InitRequestContactPointInformation_t contact_init;
    b3SetContactFilterBodyA_t contact_a;
    b3SetContactFilterBodyB_t contact_b;
    b3GetContactPointInformation_t contacts;
    int bound;
} B3;

/* ---------------------------------------------------------------------------------------------- */
/* the plugin (b3PluginAPI.h's PFN_INIT, PFN_EXIT, PFN_EXECUTE; no tick callbacks) */

/* The handshake that gives each Simulator the client handle of ITS physics server, race-free: Python takes a
 * token (plugin_token), sends it with pybullet.executePluginCommand on its own client, whose server calls
 * executePluginCommand_llt_testbed with that server's plugin context; the (token, handle) pair waits here
 * until plugin_client(token) takes it. */
#define PLUGIN_SLOTS 64
static struct {
    int token;
    b3PhysicsClientHandle h;
} plugin_slots[PLUGIN_SLOTS];
static int plugin_next_token = 1;
static long plugin_live = 0; /* plugins initialised and not yet exited */

B3_SHARED_API int initPlugin_llt_testbed(struct b3PluginContext *context)
{
    (void)context;
    plugin_live++;
    return SHARED_MEMORY_MAGIC_NUMBER;
}

B3_SHARED_API void exitPlugin_llt_testbed(struct b3PluginContext *context)
{
    (void)context;
    plugin_live--;
}

/* the token in arguments->m_ints[0]: keep (token, this server's plugin client); returns the token, or -1 */
B3_SHARED_API int executePluginCommand_llt_testbed(struct b3PluginContext *context,
                                                   const struct b3PluginArguments *arguments)
{
    if (arguments == NULL || arguments->m_numInts < 1 || arguments->m_ints[0] <= 0) return -1;
    for (int k = 0; k < PLUGIN_SLOTS; k++)
        if (plugin_slots[k].token == 0) {
            plugin_slots[k].token = arguments->m_ints[0];
            plugin_slots[k].h = context->m_physClient;
            return arguments->m_ints[0];
        }
    return -1;
}

PyDoc_STRVAR(plugin_token_doc, "plugin_token() -> int\n\nA new token (> 0) for executePluginCommand's intArgs[0].");

static PyObject *plugin_token(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    (void)args;
    (void)nargs;
    const int t = plugin_next_token;
    plugin_next_token = plugin_next_token >= 0x3fffffff ? 1 : plugin_next_token + 1;
    return PyLong_FromLong(t);
}

PyDoc_STRVAR(plugin_client_doc,
"plugin_client(token) -> int\n\n"
"The client handle (an address) that executePluginCommand with ``token`` left, taken (RuntimeError if there is none).");

static PyObject *plugin_client(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    if (nargs != 1 || !PyLong_Check(args[0])) {
        PyErr_SetString(PyExc_TypeError, "plugin_client takes one int (a token)");
        return NULL;
    }
    const long t = PyLong_AsLong(args[0]);
    if (t == -1 && PyErr_Occurred()) return NULL;
    for (int k = 0; k < PLUGIN_SLOTS; k++)
        if (plugin_slots[k].token == t && t > 0) {
            PyObject *r = PyLong_FromVoidPtr((void *)plugin_slots[k].h);
            plugin_slots[k].token = 0;
            plugin_slots[k].h = NULL;
            return r;
        }
    PyErr_Format(PyExc_RuntimeError, "no plugin client for token %ld", t);
    return NULL;
}

PyDoc_STRVAR(plugin_count_doc, "plugin_count() -> int\n\nThe number of plugins of this extension initialised and not exited.");

static PyObject *plugin_count(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    (void)args;
    (void)nargs;
    return PyLong_FromLong(plugin_live);
}

PyDoc_STRVAR(bind_bullet_doc,
"bind_bullet(path) -> None\n\n"
"Resolve Bullet's C client functions from the already-loaded module at ``path`` (pybullet.__file__):\n"
"dlopen(RTLD_NOLOAD) and dlsym. Raises RuntimeError if the module is not loaded or lacks one of them.");

static PyObject *bind_bullet(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    if (nargs != 1 || !PyUnicode_Check(args[0])) {
        PyErr_SetString(PyExc_TypeError, "bind_bullet takes one str (a path)");
        return NULL;
    }
    const char *path = PyUnicode_AsUTF8(args[0]);
    if (path == NULL) return NULL;
    void *h = dlopen(path, RTLD_NOW | RTLD_NOLOAD);
    if (h == NULL) {
        PyErr_Format(PyExc_RuntimeError, "dlopen(%s, RTLD_NOLOAD) failed: %s", path, dlerror());
        return NULL;
    }
#define SYM(field, name)                                                                                            \
    do {                                                                                                             \
        *(void **)(&B3.field) = dlsym(h, name);                                                                      \
        if (B3.field == NULL) {                                                                                      \
            dlclose(h);                                                                                              \
            B3.bound = 0;                                                                                            \
            PyErr_Format(PyExc_RuntimeError, "%s does not export %s", path, name);                                   \
            return NULL;                                                                                             \
        }                                                                                                            \
    } while (0)
    SYM(state_init, "b3RequestActualStateCommandInit");
    SYM(state_vel, "b3RequestActualStateCommandComputeLinkVelocity");
    SYM(state_fk, "b3RequestActualStateCommandComputeForwardKinematics");
    SYM(submit, "b3SubmitClientCommandAndWaitStatus");
    SYM(status_type, "b3GetStatusType");
    SYM(actual_state, "b3GetStatusActualState");
    SYM(link_state, "b3GetLinkState");
    SYM(force_init, "b3ApplyExternalForceCommandInit");
    SYM(force, "b3ApplyExternalForce");
    SYM(torque, "b3ApplyExternalTorque");
    SYM(joint_init, "b3JointControlCommandInit2");
    SYM(joint_torque, "b3JointControlSetDesiredForceTorque");
    SYM(step_init, "b3InitStepSimulationCommand");
    SYM(contact_init, "b3InitRequestContactPointInformation");
    SYM(contact_a, "b3SetContactFilterBodyA");
    SYM(contact_b, "b3SetContactFilterBodyB");
    SYM(contacts, "b3GetContactPointInformation");
#undef SYM
    dlclose(h); /* the module stays loaded (Python holds it): drop only the reference taken here */
    B3.bound = 1;
    Py_RETURN_NONE;
}

/* ---------------------------------------------------------------------------------------------- */
/* Stepper */

/* Stepper.advance's codes (= testbed.sim.stepping.ADV_*) */
enum { ADV_OK, ADV_NONFINITE, ADV_CONTACT, ADV_BULLET };

typedef struct {
    PyObject_HEAD
    WheelStep *ws; /* the constants, the output buffers, dt, the contact model */
    b3PhysicsClientHandle h;
    int body, ground, n_links_map;
    int *links;      /* n wheel links then the trailer link */
    int *rlinks;     /* the 3 reaction links */
    int *q_idx;      /* nq = n + na + 1 query joints: index into actual state Q */
    int *u_idx;      /* ... and into Qdot (also the TORQUE_CONTROL dof) */
    int *slot_of;    /* link + 1 -> wheel slot or -1 (n_links_map entries) */
    int *tr_slots;   /* the trailer's wheel slots */
    int n_tr;
    int *sq_idx, *su_idx; /* SimModel.state_joints: indices into Q and Qdot (Stepper.read) */
    int n_sj;
    double fw_k, fw_c, fw_lash, fw_half_width, trailer_sprung_kg, drag_c, aero_h;
    int fw_unlatched;
    double *mem;     /* jpos, jvel (nq each), torques (nq) */
    Link *L;         /* n + 1 */
} Stepper;

static void Stepper_dealloc(Stepper *self)
{
    Py_XDECREF(self->ws);
    PyMem_Free(self->links);
    PyMem_Free(self->sq_idx);
    PyMem_Free(self->mem);
    PyMem_Free(self->L);
    PyObject_Free(self);
}

/* a tuple or list of ints into a new int array of its length (*len); NULL with an exception */
static int *int_array(PyObject *s, const char *name, Py_ssize_t want, Py_ssize_t *len)
{
    Py_ssize_t n = seq_size(s, name, -1, -1);
    if (n < 0) return NULL;
    if (want >= 0 && n != want) {
        too_short(name, -1, -1, n, want, 1);
        return NULL;
    }
    int *a = PyMem_Malloc(sizeof(int) * (size_t)(n > 0 ? n : 1));
    if (a == NULL) {
        PyErr_NoMemory();
        return NULL;
    }
    for (Py_ssize_t k = 0; k < n; k++) {
        PyObject *o = seq_get(s, k);
        long v = PyLong_Check(o) ? PyLong_AsLong(o) : -1;
        if (!PyLong_Check(o) || (v == -1 && PyErr_Occurred()) || v < INT32_MIN || v > INT32_MAX) {
            PyErr_Clear();
            PyErr_Format(PyExc_TypeError, "%s[%zd] must be an int", name, k);
            PyMem_Free(a);
            return NULL;
        }
        a[k] = (int)v;
    }
    if (len) *len = n;
    return a;
}

/* float_tuple: _kernels.c, which includes this file */

/* a b3LinkState as getLinkState(computeLinkVelocity=1) returns it: 8 tuples of floats */
static PyObject *link_state_tuple(const struct b3LinkState *s)
{
    const double *f[8] = {s->m_worldPosition,          s->m_worldOrientation,          s->m_localInertialPosition,
                          s->m_localInertialOrientation, s->m_worldLinkFramePosition, s->m_worldLinkFrameOrientation,
                          s->m_worldLinearVelocity,     s->m_worldAngularVelocity};
    static const int len[8] = {3, 4, 3, 4, 3, 4, 3, 3};
    PyObject *t = PyTuple_New(8);
    if (t == NULL) return NULL;
    for (int k = 0; k < 8; k++) {
        PyObject *e = float_tuple(f[k], len[k]);
        if (e == NULL) {
            Py_DECREF(t);
            return NULL;
        }
        PyTuple_SET_ITEM(t, k, e);
    }
    return t;
}

static PyTypeObject StepperType;

PyDoc_STRVAR(stepper_doc,
"stepper(wheel_step, client, body, ground, links, reaction_links, q_idx, u_idx, slot_of_link, trailer_slots,\n"
"        fw_k, fw_c, fw_lash, fw_unlatched, fw_half_width, trailer_sprung_kg, drag_c, aero_h, state_q_idx,\n"
"        state_u_idx) -> Stepper\n\n"
"Bind a WheelStep (its constants, buffers, dt and contact model) to the plugin client ``client`` (plugin_client())\n"
"for Stepper.advance: ``links`` the n wheel links then the trailer link; ``reaction_links`` 3 links; ``q_idx``,\n"
"``u_idx`` the (n + na + 1) query joints' indices into the actual state's Q and Qdot (getJointInfo's qIndex,\n"
"uIndex); ``slot_of_link`` entry link + 1: the wheel slot of that link or -1; ``trailer_slots`` the trailer's wheel\n"
"slots; the fifth wheel's K_c, C_c, lash, coupler_unlatched and half the plate width; the trailer's sprung mass;\n"
"``drag_c`` AeroParams.drag_force_n(1.0); ``aero_h`` the drag's height; ``state_q_idx``, ``state_u_idx`` those of\n"
"SimModel.state_joints (Stepper.read). bind_bullet must have run.");

static PyObject *stepper_new(PyObject *mod, PyObject *const *args, Py_ssize_t nargs)
{
    (void)mod;
    if (nargs != 20) {
        PyErr_Format(PyExc_TypeError, "stepper takes 20 positional arguments, got %zd", nargs);
        return NULL;
    }
    if (!B3.bound) {
        PyErr_SetString(PyExc_RuntimeError, "bind_bullet has not run");
        return NULL;
    }
    if (!PyObject_TypeCheck(args[0], &WheelStepType)) {
        PyErr_SetString(PyExc_TypeError, "wheel_step must be a WheelStep");
        return NULL;
    }
    void *h = PyLong_AsVoidPtr(args[1]);
    if (h == NULL) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "client must be a non-null handle");
        return NULL;
    }
    Stepper *self = PyObject_New(Stepper, &StepperType);
    if (self == NULL) return NULL;
    self->ws = NULL;
    self->links = NULL;
    self->sq_idx = NULL;
    self->mem = NULL;
    self->L = NULL;
    WheelStep *ws = (WheelStep *)args[0];
    const Py_ssize_t n = ws->K.n, na = ws->K.na, nq = n + na + 1;
    self->ws = (WheelStep *)Py_NewRef(args[0]);
    self->h = (b3PhysicsClientHandle)h;
    long body = PyLong_AsLong(args[2]), ground = PyLong_AsLong(args[3]);
    if (PyErr_Occurred()) goto fail;
    self->body = (int)body;
    self->ground = (int)ground;
    /* one block of ints: links, rlinks, q_idx, u_idx, slot_of, tr_slots */
    Py_ssize_t n_map, n_tr;
    int *a_links = int_array(args[4], "links", n + 1, NULL);
    int *a_r = a_links ? int_array(args[5], "reaction_links", 3, NULL) : NULL;
    int *a_q = a_r ? int_array(args[6], "q_idx", nq, NULL) : NULL;
    int *a_u = a_q ? int_array(args[7], "u_idx", nq, NULL) : NULL;
    int *a_s = a_u ? int_array(args[8], "slot_of_link", -1, &n_map) : NULL;
    int *a_t = a_s ? int_array(args[9], "trailer_slots", -1, &n_tr) : NULL;
    if (a_t != NULL) {
        size_t tot = (size_t)(n + 1 + 3 + 2 * nq + n_map + n_tr);
        self->links = PyMem_Malloc(sizeof(int) * tot);
        if (self->links == NULL) PyErr_NoMemory();
    }
    if (self->links != NULL) {
        int *p = self->links;
        memcpy(p, a_links, sizeof(int) * (size_t)(n + 1));
        self->rlinks = p += n + 1;
        memcpy(p, a_r, sizeof(int) * 3);
        self->q_idx = p += 3;
        memcpy(p, a_q, sizeof(int) * (size_t)nq);
        self->u_idx = p += nq;
        memcpy(p, a_u, sizeof(int) * (size_t)nq);
        self->slot_of = p += nq;
        memcpy(p, a_s, sizeof(int) * (size_t)n_map);
        self->tr_slots = p += n_map;
        memcpy(p, a_t, sizeof(int) * (size_t)n_tr);
        self->n_links_map = (int)n_map;
        self->n_tr = (int)n_tr;
    }
    PyMem_Free(a_links);
    PyMem_Free(a_r);
    PyMem_Free(a_q);
    PyMem_Free(a_u);
    PyMem_Free(a_s);
    PyMem_Free(a_t);
    if (self->links == NULL) goto fail;
    for (int k = 0; k < self->n_tr; k++)
        if (self->tr_slots[k] < 0 || self->tr_slots[k] >= n) {
            PyErr_Format(PyExc_ValueError, "trailer_slots[%d] = %d is out of range", k, self->tr_slots[k]);
            goto fail;
        }
    for (int k = 0; k < self->n_links_map; k++)
        if (self->slot_of[k] < -1 || self->slot_of[k] >= n) {
            PyErr_Format(PyExc_ValueError, "slot_of_link[%d] = %d is out of range", k, self->slot_of[k]);
            goto fail;
        }
    int unl;
    if (arg_double(args[10], "fw_k", &self->fw_k) < 0 || arg_double(args[11], "fw_c", &self->fw_c) < 0 ||
        arg_double(args[12], "fw_lash", &self->fw_lash) < 0 || arg_bool(args[13], "fw_unlatched", &unl) < 0 ||
        arg_double(args[14], "fw_half_width", &self->fw_half_width) < 0 ||
        arg_double(args[15], "trailer_sprung_kg", &self->trailer_sprung_kg) < 0 ||
        arg_double(args[16], "drag_c", &self->drag_c) < 0 || arg_double(args[17], "aero_h", &self->aero_h) < 0)
        goto fail;
    self->fw_unlatched = unl;
    Py_ssize_t n_sj, n_su;
    int *a_sq = int_array(args[18], "state_q_idx", -1, &n_sj);
    int *a_su = a_sq ? int_array(args[19], "state_u_idx", n_sj, &n_su) : NULL;
    if (a_su != NULL) {
        self->sq_idx = PyMem_Malloc(sizeof(int) * (size_t)(2 * (n_sj > 0 ? n_sj : 1)));
        if (self->sq_idx == NULL) PyErr_NoMemory();
        else {
            memcpy(self->sq_idx, a_sq, sizeof(int) * (size_t)n_sj);
            self->su_idx = self->sq_idx + n_sj;
            memcpy(self->su_idx, a_su, sizeof(int) * (size_t)n_sj);
            self->n_sj = (int)n_sj;
        }
    }
    PyMem_Free(a_sq);
    PyMem_Free(a_su);
    if (self->sq_idx == NULL) goto fail;
    self->mem = PyMem_Malloc(sizeof(double) * (size_t)(3 * nq));
    self->L = PyMem_Malloc(sizeof(Link) * (size_t)(n + 1));
    if (self->mem == NULL || self->L == NULL) {
        PyErr_NoMemory();
        goto fail;
    }
    return (PyObject *)self;
fail:
    Py_DECREF(self);
    return NULL;
}

PyDoc_STRVAR(Stepper_advance_doc,
"advance(n_steps, q_drive, trailer_weight_n, kingpin_load_n, prev_vz) -> (done, code, kingpin_load_n, tl, fz, fx, fy)\n\n"
"Up to ``n_steps`` physics steps of Simulator.step (tyre model on) with the drive torque per driven wheel\n"
"``q_drive``; ``prev_vz``: the trailer's vertical velocity at the start of the step before (None before the\n"
"first step of the simulation: the kingpin load is then kept). Returns the steps made, ADV_OK or the code of\n"
"the step not made (ADV_NONFINITE, ADV_CONTACT, ADV_BULLET: a command failed), the kingpin load, the trailer's\n"
"link state read at the start of the last step made (getLinkState's 8 tuples; None if none was made) and\n"
"F_z, F_x, F_y per wheel of the last step made (new lists).");

static PyObject *Stepper_advance(Stepper *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 5) {
        PyErr_Format(PyExc_TypeError, "advance takes 5 positional arguments, got %zd", nargs);
        return NULL;
    }
    Py_ssize_t n_steps;
    double q_drive, tw, load, prev_vz = 0.0;
    if (arg_index(args[0], "n_steps", 0, PY_SSIZE_T_MAX, &n_steps) < 0 || arg_double(args[1], "q_drive", &q_drive) < 0 ||
        arg_double(args[2], "trailer_weight_n", &tw) < 0 || arg_double(args[3], "kingpin_load_n", &load) < 0)
        return NULL;
    int has_prev = args[4] != Py_None;
    if (has_prev && arg_double(args[4], "prev_vz", &prev_vz) < 0) return NULL;
    const WheelStep *ws = self->ws;
    const WConsts *K = &ws->K;
    const Py_ssize_t n = K->n, na = K->na, nq = n + na + 1;
    const int spring = ws->spring, body = self->body;
    const double dt = ws->dt;
    double *jpos = self->mem, *jvel = jpos + nq, *tq = jvel + nq;
    double *fz_b = ws->scratch, *mxa = fz_b + n, *mya = mxa + n;
    const double *out = K->out;
    Link *L = self->L;
    b3PhysicsClientHandle h = self->h;
    struct b3LinkState s, tl_last;
    int have_tl = 0, code = ADV_OK;
    Py_ssize_t done = 0;
    for (; done < n_steps; done++) {
        /* 1. the state, one round trip */
        b3SharedMemoryCommandHandle cmd = B3.state_init(h, body);
        B3.state_vel(cmd, 1);
        B3.state_fk(cmd, 1);
        b3SharedMemoryStatusHandle st = B3.submit(h, cmd);
        const double *Q = NULL, *Qd = NULL;
        int nQ = 0, nU = 0;
        if (B3.status_type(st) != CMD_ACTUAL_STATE_UPDATE_COMPLETED ||
            !B3.actual_state(st, NULL, &nQ, &nU, NULL, &Q, &Qd, NULL)) {
            code = ADV_BULLET;
            break;
        }
        for (Py_ssize_t j = 0; j < nq; j++) {
            if (self->q_idx[j] < 0 || self->q_idx[j] >= nQ || self->u_idx[j] < 0 || self->u_idx[j] >= nU) {
                code = ADV_BULLET;
                break;
            }
            jpos[j] = Q[self->q_idx[j]];
            jvel[j] = Qd[self->u_idx[j]];
        }
        if (code != ADV_OK) break;
        struct b3LinkState tl_now;
        for (Py_ssize_t i = 0; i <= n; i++) {
            if (!B3.link_state(h, st, self->links[i], &s)) {
                code = ADV_BULLET;
                break;
            }
            memcpy(L[i].p, s.m_worldPosition, sizeof L[i].p);
            memcpy(L[i].q, s.m_worldOrientation, sizeof L[i].q);
            memcpy(L[i].v, s.m_worldLinearVelocity, sizeof L[i].v);
            memcpy(L[i].w, s.m_worldAngularVelocity, sizeof L[i].w);
        }
        if (code != ADV_OK) break;
        tl_now = s; /* the trailer, last */
        const double pb0 = Q[0], pb1 = Q[1], vb0 = Qd[0], vb1 = Qd[1];
        /* 2. Bullet contact: the sums of client.contact_sums over the contacts of the last step */
        if (!spring) {
            for (Py_ssize_t i = 0; i < 3 * n; i++) fz_b[i] = 0.0;
            cmd = B3.contact_init(h);
            B3.contact_a(cmd, body);
            B3.contact_b(cmd, self->ground);
            st = B3.submit(h, cmd);
            if (B3.status_type(st) != CMD_CONTACT_POINT_INFORMATION_COMPLETED) {
                code = ADV_BULLET;
                break;
            }
            struct b3ContactInformation ci;
            B3.contacts(h, &ci);
            for (int c = 0; c < ci.m_numContactPoints; c++) {
                const struct b3ContactPointData *cp = &ci.m_contactPointData[c];
                const int li = cp->m_linkIndexA + 1;
                const int i = (li >= 0 && li < self->n_links_map) ? self->slot_of[li] : -1;
                if (i < 0) {
                    code = ADV_CONTACT;
                    break;
                }
                const double f = cp->m_normalForce;
                fz_b[i] += f;
                mxa[i] += f * cp->m_positionOnBInWS[0];
                mya[i] += f * cp->m_positionOnBInWS[1];
            }
            if (code != ADV_OK) break;
        }
        /* 3-6. the wheels (Simulator._forces_compiled) */
        const double chk = wheel_math(K, L, jpos, jvel, spring, 1, fz_b, mxa, mya, dt, q_drive, ws->spin_smooth,
                                      ws->tam);
        if (!isfinite(chk)) {
            code = ADV_NONFINITE;
            break;
        }
        /* 6. the kingpin load from the trailer's vertical balance, the fifth-wheel coupling */
        const double *tv = L[n].v;
        if (has_prev) {
            double f_t = 0.0;
            for (int k = 0; k < self->n_tr; k++) f_t += out[OUT_FZ * n + self->tr_slots[k]];
            load = tw + self->trailer_sprung_kg * (tv[2] - prev_vz) / dt - f_t;
        }
        const double phi = jpos[nq - 1], rate = jvel[nq - 1], lash = self->fw_lash;
        const double lo = -lash;
        const double c1 = lo > phi ? lo : phi;   /* max(phi, -lash) */
        const double c2 = lash < c1 ? lash : c1; /* min(..., lash) */
        const double tau = -self->fw_k * (phi - c2) - self->fw_c * rate;
        const double lim = !self->fw_unlatched ? INFINITY : (load > 0.0 ? self->fw_half_width * load : 0.0);
        for (Py_ssize_t j = 0; j < n + na; j++) tq[j] = K->torques[j];
        tq[nq - 1] = tau > lim ? lim : tau < -lim ? -lim : tau;
        /* 4. the tyre forces, one command each; 5. the housing reactions */
        for (Py_ssize_t i = 0; i < n; i++) {
            if (out[OUT_APPLY * n + i] == 0.0) continue;
            const double v[3] = {out[OUT_FX_W * n + i], out[OUT_FY_W * n + i], out[OUT_FZ_W * n + i]};
            const double pt[3] = {out[OUT_CX * n + i], out[OUT_CY * n + i], 0.0};
            cmd = B3.force_init(h);
            B3.force(cmd, body, self->links[i], v, pt, EF_WORLD_FRAME);
            B3.submit(h, cmd);
        }
        for (int r = 0; r < 3; r++) {
            cmd = B3.force_init(h);
            B3.torque(cmd, body, self->rlinks[r], K->react + 3 * r, EF_WORLD_FRAME);
            B3.submit(h, cmd);
        }
        /* 5-6. the joint torques */
        cmd = B3.joint_init(h, body, CONTROL_MODE_TORQUE);
        for (Py_ssize_t j = 0; j < nq; j++) B3.joint_torque(cmd, self->u_idx[j], tq[j]);
        B3.submit(h, cmd);
        /* 8. aerodynamic drag (Simulator._apply_drag) */
        const double vh = py_hypot(vb0, vb1);
        if (vh > 0.0) {
            const double k = self->drag_c * c_pow2(vh) / vh;
            const double f[3] = {-k * vb0, -k * vb1, 0.0};
            const double pt[3] = {pb0, pb1, self->aero_h};
            cmd = B3.force_init(h);
            B3.force(cmd, body, -1, f, pt, EF_WORLD_FRAME);
            B3.submit(h, cmd);
        }
        /* 9. step */
        st = B3.submit(h, B3.step_init(h));
        if (B3.status_type(st) != CMD_STEP_FORWARD_SIMULATION_COMPLETED) {
            code = ADV_BULLET;
            break;
        }
        prev_vz = tv[2];
        has_prev = 1;
        tl_last = tl_now;
        have_tl = 1;
    }
    PyObject *tl = have_tl ? link_state_tuple(&tl_last) : Py_NewRef(Py_None);
    PyObject *fz = tl ? float_list(out + OUT_FZ * n, n) : NULL;
    PyObject *fx = fz ? float_list(out + OUT_FX * n, n) : NULL;
    PyObject *fy = fx ? float_list(out + OUT_FY * n, n) : NULL;
    if (fy == NULL) {
        Py_XDECREF(tl);
        Py_XDECREF(fz);
        Py_XDECREF(fx);
        return NULL;
    }
    return Py_BuildValue("(niNNNNN)", done, code, PyFloat_FromDouble(load), tl, fz, fx, fy);
}

PyDoc_STRVAR(Stepper_read_doc,
"read() -> (pb, qb, vb, wb, tl, js, ws)\n\n"
"Simulator.state's PyBullet readings in one actual-state round trip (link velocities and forward kinematics on):\n"
"the base position, quaternion, velocity and angular velocity (getBasePositionAndOrientation, getBaseVelocity),\n"
"the trailer's getLinkState(computeLinkVelocity=1) (8 tuples), the (position, velocity) of each state joint\n"
"(getJointStates' first two fields) and the (position, quaternion) of each wheel link (getLinkStates' first two).");

static PyObject *Stepper_read(Stepper *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)args;
    if (nargs != 0) {
        PyErr_Format(PyExc_TypeError, "read takes no arguments, got %zd", nargs);
        return NULL;
    }
    b3PhysicsClientHandle h = self->h;
    const Py_ssize_t n = self->ws->K.n;
    b3SharedMemoryCommandHandle cmd = B3.state_init(h, self->body);
    B3.state_vel(cmd, 1);
    B3.state_fk(cmd, 1);
    b3SharedMemoryStatusHandle st = B3.submit(h, cmd);
    const double *Q = NULL, *Qd = NULL;
    int nQ = 0, nU = 0;
    if (B3.status_type(st) != CMD_ACTUAL_STATE_UPDATE_COMPLETED ||
        !B3.actual_state(st, NULL, &nQ, &nU, NULL, &Q, &Qd, NULL) || nQ < 7 || nU < 6) {
        PyErr_SetString(PyExc_RuntimeError, "the actual-state request failed");
        return NULL;
    }
    struct b3LinkState s;
    PyObject *pb = NULL, *qb = NULL, *vb = NULL, *wb = NULL, *tl = NULL, *js = NULL, *ws = NULL;
    pb = float_tuple(Q, 3);
    qb = pb ? float_tuple(Q + 3, 4) : NULL;
    vb = qb ? float_tuple(Qd, 3) : NULL;
    wb = vb ? float_tuple(Qd + 3, 3) : NULL;
    if (wb == NULL) goto fail;
    if (!B3.link_state(h, st, self->links[n], &s)) {
        PyErr_SetString(PyExc_RuntimeError, "no link state for the trailer");
        goto fail;
    }
    tl = link_state_tuple(&s);
    js = tl ? PyList_New(self->n_sj) : NULL;
    if (js == NULL) goto fail;
    for (int j = 0; j < self->n_sj; j++) {
        const int qi = self->sq_idx[j], ui = self->su_idx[j];
        if (qi < 0 || qi >= nQ || ui < 0 || ui >= nU) {
            PyErr_Format(PyExc_ValueError, "state joint %d: index out of the actual state", j);
            goto fail;
        }
        PyObject *e = Py_BuildValue("(dd)", Q[qi], Qd[ui]);
        if (e == NULL) goto fail;
        PyList_SET_ITEM(js, j, e);
    }
    ws = PyList_New(n);
    if (ws == NULL) goto fail;
    for (Py_ssize_t i = 0; i < n; i++) {
        if (!B3.link_state(h, st, self->links[i], &s)) {
            PyErr_SetString(PyExc_RuntimeError, "no link state for a wheel");
            goto fail;
        }
        PyObject *a = float_tuple(s.m_worldPosition, 3), *b = a ? float_tuple(s.m_worldOrientation, 4) : NULL;
        PyObject *e = b ? PyTuple_Pack(2, a, b) : NULL;
        Py_XDECREF(a);
        Py_XDECREF(b);
        if (e == NULL) goto fail;
        PyList_SET_ITEM(ws, i, e);
    }
    return Py_BuildValue("(NNNNNNN)", pb, qb, vb, wb, tl, js, ws);
fail:
    Py_XDECREF(pb);
    Py_XDECREF(qb);
    Py_XDECREF(vb);
    Py_XDECREF(wb);
    Py_XDECREF(tl);
    Py_XDECREF(js);
    Py_XDECREF(ws);
    return NULL;
}

PyDoc_STRVAR(Stepper_poses_doc,
"poses(links) -> list\n\n"
"(x, y, z, qx, qy, qz, qw) of each link of ``links`` (a tuple of ints; -1: the base), flattened, from one\n"
"actual-state round trip with forward kinematics: the values of getBasePositionAndOrientation and\n"
"getLinkStates(computeForwardKinematics=1)'s first two fields (Simulator.pose_values).");

static PyObject *Stepper_poses(Stepper *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 1 || !PyTuple_Check(args[0])) {
        PyErr_SetString(PyExc_TypeError, "poses takes one tuple of link indices");
        return NULL;
    }
    PyObject *links = args[0];
    const Py_ssize_t nl = PyTuple_GET_SIZE(links);
    b3PhysicsClientHandle h = self->h;
    b3SharedMemoryCommandHandle cmd = B3.state_init(h, self->body);
    B3.state_fk(cmd, 1);
    b3SharedMemoryStatusHandle st = B3.submit(h, cmd);
    const double *Q = NULL;
    int nQ = 0;
    if (B3.status_type(st) != CMD_ACTUAL_STATE_UPDATE_COMPLETED ||
        !B3.actual_state(st, NULL, &nQ, NULL, NULL, &Q, NULL, NULL) || nQ < 7) {
        PyErr_SetString(PyExc_RuntimeError, "the actual-state request failed");
        return NULL;
    }
    PyObject *out = PyList_New(7 * nl);
    if (out == NULL) return NULL;
    struct b3LinkState s;
    for (Py_ssize_t k = 0; k < nl; k++) {
        const long li = PyLong_AsLong(PyTuple_GET_ITEM(links, k));
        if (li == -1 && PyErr_Occurred()) goto fail;
        double v[7];
        if (li == -1) {
            memcpy(v, Q, sizeof v);
        }
        else {
            if (li < -1 || li > INT32_MAX || !B3.link_state(h, st, (int)li, &s)) {
                PyErr_Format(PyExc_ValueError, "no link state for link %ld", li);
                goto fail;
            }
            memcpy(v, s.m_worldPosition, 3 * sizeof(double));
            memcpy(v + 3, s.m_worldOrientation, 4 * sizeof(double));
        }
        for (int j = 0; j < 7; j++) {
            PyObject *f = PyFloat_FromDouble(v[j]);
            if (f == NULL) goto fail;
            PyList_SET_ITEM(out, 7 * k + j, f);
        }
    }
    return out;
fail:
    Py_DECREF(out);
    return NULL;
}

static PyMethodDef Stepper_methods[] = {
    {"poses", (PyCFunction)(void (*)(void))Stepper_poses, METH_FASTCALL, Stepper_poses_doc},
    {"advance", (PyCFunction)(void (*)(void))Stepper_advance, METH_FASTCALL, Stepper_advance_doc},
    {"read", (PyCFunction)(void (*)(void))Stepper_read, METH_FASTCALL, Stepper_read_doc},
    {NULL, NULL, 0, NULL},
};

static PyTypeObject StepperType = {
    PyVarObject_HEAD_INIT(NULL, 0).tp_name = "testbed.sim._kernels.Stepper",
    .tp_basicsize = sizeof(Stepper),
    .tp_dealloc = (destructor)Stepper_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Simulator.step's physics steps in C through Bullet's C API (made by stepper()).",
    .tp_methods = Stepper_methods,
};
