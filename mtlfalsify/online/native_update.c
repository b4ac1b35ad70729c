/* One sample into the compiled engine from C: the per-sample update's fast path.
 *
 * See mtlfalsify/online/native_update.py, which compiles this file on first use and binds
 * an Update object as a monitor's `update`. The object is called as update(time, x=...,
 * y=...): a vectorcall, so no argument tuple or keyword dict is built. Where the time and
 * every signal is a float or an np.float64 (the kinds a stream of floats, or a loop over a
 * float64 array, passes), it writes them into the engine's slots, calls the numba-compiled
 * step (mtlfalsify/online/stepper.py, `_native_step`) through its C address, and returns:
 *   - in the steady state (one new root value), the reused or a new _Single verdict holding
 *     `time + value * 1j` in its `_step` slot, as the Python update does;
 *   - where the step took the sample and nothing became final, the monitor's empty verdicts;
 * each preceded by verdicts an earlier flush left pending (monitor._deliver). Everything
 * else is handed to Python unchanged: any other argument shape, kind of value or missing
 * signal to `before` (the generated Python update: the same semantics, the checked paths),
 * and any other answer of the step (a count of new values, or the sample refused) to
 * `after(code, time, signals)`. Keywords that name no signal are ignored, as the Python
 * update's **signals are.
 *
 * Written by hand because nothing else gets from a Python call with keywords to a numba
 * function without building the call's tuple and dict: numba's own wrappers take an argument
 * tuple (METH_VARARGS), and ctypes/cffi calls cost more than the whole step.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stddef.h>
#include <stdint.h>

typedef int64_t (*step_function)(int64_t);

typedef struct {
    PyObject_HEAD
    vectorcallfunc vectorcall;
    PyObject *names;     /* the signals, in slot order: a tuple of interned str */
    double *slots;       /* the engine's slots (params[0]) */
    double *scratch;     /* [sample time, verdict time, verdict value] */
    step_function step;  /* the compiled step: header address -> code */
    int64_t header;      /* its argument */
    int64_t steady;      /* the code of the steady state */
    PyTypeObject *numpy_float; /* np.float64 (a float subclass of float's layout) */
    PyObject *monitor;
    PyObject *empty;     /* the monitor's empty verdicts */
    PyObject *single;    /* the _Single class */
    PyObject *last;      /* the latest steady verdict (reused while only this holds it) */
    PyObject *before;    /* the Python update, for anything else */
    PyObject *after;     /* after(code, time, signals) for any other answer of the step */
} Update;

static PyObject *STEP_NAME, *PENDING_NAME, *DELIVER_NAME;

static inline int is_plain_float(Update *self, PyObject *value) {
    PyTypeObject *kind = Py_TYPE(value);
    return kind == &PyFloat_Type || kind == self->numpy_float;
}

/* The value of keyword `name` among the call's keywords, or NULL where it is not given. */
static PyObject *keyword(PyObject *name, PyObject *const *values, PyObject *kwnames) {
    Py_ssize_t count = PyTuple_GET_SIZE(kwnames);
    for (Py_ssize_t j = 0; j < count; j++) {
        if (PyTuple_GET_ITEM(kwnames, j) == name) { /* (call sites' keywords are interned) */
            return values[j];
        }
    }
    for (Py_ssize_t j = 0; j < count; j++) {
        PyObject *other = PyTuple_GET_ITEM(kwnames, j);
        if (PyUnicode_Check(other) && PyUnicode_Compare(other, name) == 0) {
            return values[j];
        }
    }
    return NULL;
}

static PyObject *call_after(Update *self, int64_t code, PyObject *const *args,
                            PyObject *kwnames) {
    PyObject *signals = PyDict_New();
    if (signals == NULL) {
        return NULL;
    }
    Py_ssize_t count = PyTuple_GET_SIZE(kwnames);
    for (Py_ssize_t j = 0; j < count; j++) {
        if (PyDict_SetItem(signals, PyTuple_GET_ITEM(kwnames, j), args[1 + j]) < 0) {
            Py_DECREF(signals);
            return NULL;
        }
    }
    PyObject *result = PyObject_CallFunction(self->after, "LOO", (long long)code, args[0],
                                             signals);
    Py_DECREF(signals);
    return result;
}

static PyObject *update_vectorcall(PyObject *callable, PyObject *const *args, size_t nargsf,
                                   PyObject *kwnames) {
    Update *self = (Update *)callable;
    if (PyVectorcall_NARGS(nargsf) != 1 || kwnames == NULL || !is_plain_float(self, args[0])) {
        return PyObject_Vectorcall(self->before, args, nargsf, kwnames);
    }
    Py_ssize_t count = PyTuple_GET_SIZE(self->names);
    for (Py_ssize_t i = 0; i < count; i++) {
        PyObject *value = keyword(PyTuple_GET_ITEM(self->names, i), args + 1, kwnames);
        if (value == NULL || !is_plain_float(self, value)) {
            if (PyErr_Occurred()) {
                return NULL;
            }
            return PyObject_Vectorcall(self->before, args, nargsf, kwnames);
        }
        self->slots[i] = PyFloat_AS_DOUBLE(value);
    }
    self->scratch[0] = PyFloat_AS_DOUBLE(args[0]);
    int64_t code = self->step(self->header);
    PyObject *verdicts;
    if (code == self->steady) {
        PyObject *step = PyComplex_FromDoubles(self->scratch[1], self->scratch[2]);
        if (step == NULL) {
            return NULL;
        }
        if (self->last == NULL || Py_REFCNT(self->last) != 1) {
            PyObject *fresh = PyObject_CallNoArgs(self->single);
            if (fresh == NULL) {
                Py_DECREF(step);
                return NULL;
            }
            Py_XSETREF(self->last, fresh);
        }
        int failed = PyObject_SetAttr(self->last, STEP_NAME, step);
        Py_DECREF(step);
        if (failed) {
            return NULL;
        }
        verdicts = self->last;
    } else if (code == 0) {
        verdicts = self->empty;
    } else {
        return call_after(self, code, args, kwnames);
    }
    PyObject *pending = PyObject_GetAttr(self->monitor, PENDING_NAME);
    if (pending == NULL) {
        return NULL;
    }
    Py_DECREF(pending);  /* (only its identity is read: the monitor holds it) */
    if (pending != self->empty) {
        return PyObject_CallMethodOneArg(self->monitor, DELIVER_NAME, verdicts);
    }
    Py_INCREF(verdicts);
    return verdicts;
}

static int update_init(Update *self, PyObject *args, PyObject *kwds) {
    PyObject *names, *numpy_float, *monitor, *single, *before, *after;
    long long slots, scratch, step, header, steady;
    static char *keywords[] = {"names", "slots", "scratch", "step", "header", "steady",
                               "numpy_float", "monitor", "single", "before", "after", NULL};
    if (!PyArg_ParseTupleAndKeywords(args, kwds, "O!LLLLLO!OOOO:Update", keywords,
                                     &PyTuple_Type, &names, &slots, &scratch, &step,
                                     &header, &steady, &PyType_Type, &numpy_float, &monitor,
                                     &single, &before, &after)) {
        return -1;
    }
    if (!slots || !scratch || !step) {
        PyErr_SetString(PyExc_ValueError, "Update: a null address");
        return -1;
    }
    Py_ssize_t count = PyTuple_GET_SIZE(names);
    PyObject *interned = PyTuple_New(count);
    if (interned == NULL) {
        return -1;
    }
    for (Py_ssize_t i = 0; i < count; i++) {
        PyObject *name = PyTuple_GET_ITEM(names, i);
        if (!PyUnicode_CheckExact(name)) {
            Py_DECREF(interned);
            PyErr_SetString(PyExc_TypeError, "Update: names must be a tuple of str");
            return -1;
        }
        Py_INCREF(name);
        PyUnicode_InternInPlace(&name);
        PyTuple_SET_ITEM(interned, i, name);
    }
    PyObject *empty = PyObject_GetAttrString(monitor, "_empty");
    if (empty == NULL) {
        Py_DECREF(interned);
        return -1;
    }
    Py_XSETREF(self->names, interned);
    Py_XSETREF(self->empty, empty);
    Py_INCREF(numpy_float);
    Py_XSETREF(self->numpy_float, (PyTypeObject *)numpy_float);
    Py_INCREF(monitor);
    Py_XSETREF(self->monitor, monitor);
    Py_INCREF(single);
    Py_XSETREF(self->single, single);
    Py_INCREF(before);
    Py_XSETREF(self->before, before);
    Py_INCREF(after);
    Py_XSETREF(self->after, after);
    Py_CLEAR(self->last);
    self->slots = (double *)(intptr_t)slots;
    self->scratch = (double *)(intptr_t)scratch;
    self->step = (step_function)(intptr_t)step;
    self->header = (int64_t)header;
    self->steady = (int64_t)steady;
    self->vectorcall = update_vectorcall;
    return 0;
}

static int update_traverse(Update *self, visitproc visit, void *arg) {
    Py_VISIT(self->names);
    Py_VISIT(self->numpy_float);
    Py_VISIT(self->monitor);
    Py_VISIT(self->empty);
    Py_VISIT(self->single);
    Py_VISIT(self->last);
    Py_VISIT(self->before);
    Py_VISIT(self->after);
    return 0;
}

static int update_clear(Update *self) {
    Py_CLEAR(self->names);
    Py_CLEAR(self->numpy_float);
    Py_CLEAR(self->monitor);
    Py_CLEAR(self->empty);
    Py_CLEAR(self->single);
    Py_CLEAR(self->last);
    Py_CLEAR(self->before);
    Py_CLEAR(self->after);
    return 0;
}

static void update_dealloc(Update *self) {
    PyObject_GC_UnTrack(self);
    update_clear(self);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static PyObject *update_new(PyTypeObject *type, PyObject *args, PyObject *kwds) {
    Update *self = (Update *)type->tp_alloc(type, 0);
    if (self != NULL) {
        self->vectorcall = NULL;  /* (until __init__: a call then goes through tp_call) */
    }
    return (PyObject *)self;
}

static PyObject *update_call(PyObject *callable, PyObject *args, PyObject *kwds) {
    Update *self = (Update *)callable;
    if (self->vectorcall == NULL) {
        PyErr_SetString(PyExc_TypeError, "Update: not initialised");
        return NULL;
    }
    return PyVectorcall_Call(callable, args, kwds);
}

static PyObject *update_wrapped(Update *self, void *closure) {
    if (self->before == NULL) {
        Py_RETURN_NONE;
    }
    Py_INCREF(self->before);
    return self->before;
}

static PyGetSetDef update_getset[] = {
    {"__wrapped__", (getter)update_wrapped, NULL,
     "The Python update this one stands for (its signature and documentation).", NULL},
    {NULL},
};

static PyTypeObject UpdateType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "mtlfalsify_native_update.Update",
    .tp_doc = "OnlineMonitor.update on the compiled engine, called from C "
              "(see OnlineMonitor.update).",
    .tp_basicsize = sizeof(Update),
    .tp_flags = Py_TPFLAGS_DEFAULT | Py_TPFLAGS_HAVE_GC | Py_TPFLAGS_HAVE_VECTORCALL,
    .tp_vectorcall_offset = offsetof(Update, vectorcall),
    .tp_call = update_call,
    .tp_new = update_new,
    .tp_init = (initproc)update_init,
    .tp_traverse = (traverseproc)update_traverse,
    .tp_clear = (inquiry)update_clear,
    .tp_dealloc = (destructor)update_dealloc,
    .tp_getset = update_getset,
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "mtlfalsify_native_update",
    "The per-sample update's fast path in C (see mtlfalsify/online/native_update.py).", -1,
    NULL,
};

PyMODINIT_FUNC PyInit_mtlfalsify_native_update(void) {
    STEP_NAME = PyUnicode_InternFromString("_step");
    PENDING_NAME = PyUnicode_InternFromString("_pending");
    DELIVER_NAME = PyUnicode_InternFromString("_deliver");
    if (STEP_NAME == NULL || PENDING_NAME == NULL || DELIVER_NAME == NULL) {
        return NULL;
    }
    if (PyType_Ready(&UpdateType) < 0) {
        return NULL;
    }
    PyObject *m = PyModule_Create(&module);
    if (m == NULL) {
        return NULL;
    }
    Py_INCREF(&UpdateType);
    if (PyModule_AddObject(m, "Update", (PyObject *)&UpdateType) < 0) {
        Py_DECREF(&UpdateType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
