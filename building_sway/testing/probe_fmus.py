"""Small FMUs for testing and benchmarking co-simulation masters.

Two FMI 2.0 co-simulation FMUs with the same dynamics, a first-order lag driven by a held
input::

    x' = -a x + k u,   y = x,   x(t0) = x0                                         (1)

integrated *exactly* over a communication step [t, t + h] with u held (zero-order hold)::

    x(t + h) = exp(-a h) x(t) + (1 - exp(-a h)) k u / a                            (2)

so that a master coupling two of them reproduces the closed-form discrete recursion of
:mod:`building_sway.testing.linear_pair` to round-off.

:func:`build_linear_lag_fmu`
    The lag as a pythonfmu 0.7.0 FMU (Python slave). Parameter ``max_step`` [s] (> 0) makes
    it refuse longer steps with ``fmi2Discard`` (to test retries); ``canGetAndSetFMUstate``
    is a build option (to test a master's refusal of rollback).
:func:`build_probe_fmu`
    The lag in C (compiled with the system C compiler), which can also fail on purpose:
    the step that ends after ``fail_time`` [s] returns the status ``fail_status``
    (1 warning -- only the step containing ``fail_time`` --, 2 discard, 3 error, 4 fatal)
    and logs why; steps longer than ``max_step`` are discarded. Its FMI calls cost next to
    nothing, which isolates a master's own overhead in benchmarks.

Both builders write into a folder of the caller's choice and never import the FMU into the
calling process. Every pythonfmu FMU of a process shares one interpreter and its module
cache, so the lag's Python modules carry a digest of their source in their names.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path

from ..errors import FMUError
from ..fmu.native import SHIM_SOURCE_DIR

__all__ = ["build_linear_lag_fmu", "build_probe_fmu", "LINEAR_LAG_VARIABLES"]

#: Variables of both FMUs: name -> (type, causality, start).
LINEAR_LAG_VARIABLES = {
    "a": ("Real", "parameter", 1.0),
    "k": ("Real", "parameter", 1.0),
    "x0": ("Real", "parameter", 0.0),
    "max_step": ("Real", "parameter", 0.0),
    "u": ("Real", "input", 0.0),
    "y": ("Real", "output", None),
}

# --- pythonfmu lag ----------------------------------------------------------------------------

# The slave lives in a module of its own: pythonfmu 0.7.0 executes the entry script again on
# every fmi2Instantiate, so a class defined there would be re-created each time.
_LAG_IMPL = '''\
"""First-order lag x' = -a x + k u, y = x, exact over a step with u held (building_sway)."""
import math
from xml.etree.ElementTree import Element

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Initial

#: One reference per execution of the entry script (pythonfmu 0.7.0 drops one reference to
#: the entry module's namespace on every instantiation).
ENTRY_NAMESPACES = []


class LinearLag(Fmi2Slave):
    description = "x' = -a x + k u, y = x, integrated exactly with u held over each step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a, self.k, self.x0, self.max_step = 1.0, 1.0, 0.0, 0.0
        self.u, self.x = 0.0, 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                   initial=Fmi2Initial.exact)
        for name in ("a", "k", "max_step"):
            self.register_variable(Real(name, **par))
        self.register_variable(Real("x0", getter=lambda: self.x0, setter=self._set_x0, **par))
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous,
                                    getter=lambda: self.x))

    def _set_x0(self, value):
        self.x0 = self.x = float(value)

    def do_step(self, current_time, step_size):
        if self.max_step > 0.0 and step_size > self.max_step * (1.0 + 1e-12):
            return False  # fmi2Discard, state unchanged
        decay = math.exp(-self.a * step_size)
        self.x = decay * self.x + (-math.expm1(-self.a * step_size)) * self.k * self.u / self.a
        return True

    def _get_fmu_state(self):
        return dict(a=self.a, k=self.k, x0=self.x0, max_step=self.max_step, u=self.u, x=self.x)

    def _set_fmu_state(self, state):
        for name, value in state.items():
            setattr(self, name, value)

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        names = [sv.get("name") for sv in root.find("ModelVariables")]
        y, x0 = str(names.index("y") + 1), str(names.index("x0") + 1)
        outputs = Element("Outputs")
        outputs.append(Element("Unknown", index=y, dependencies=""))
        initial = Element("InitialUnknowns")
        initial.append(Element("Unknown", index=y, dependencies=x0))
        structure.extend([outputs, initial])
        return root
'''

_LAG_ENTRY = '''\
"""Entry script of the LinearLag FMU (see {impl}.py)."""
import importlib

LinearLag = importlib.import_module("{impl}").LinearLag
importlib.import_module("{impl}").ENTRY_NAMESPACES.append(globals())
'''

_PYTHONFMU_BUILD = """
import sys
from pythonfmu import FmuBuilder
script, project, dest, state = sys.argv[1:5]
flag = state == "1"
print(FmuBuilder.build_FMU(script, dest=dest, project_files=[project],
                           canGetAndSetFMUstate=flag, canSerializeFMUstate=flag,
                           needsExecutionTool=False))
"""


def build_linear_lag_fmu(out_path: str | os.PathLike, *, can_get_and_set_state: bool = True
                         ) -> Path:
    """Build the pythonfmu LinearLag FMU (Eqs. 1-2 of the module docstring).

    Parameters
    ----------
    out_path : path
        The ``.fmu`` file to write (its folder is created if missing).
    can_get_and_set_state : bool
        Value of the ``canGetAndSetFMUstate`` (and ``canSerializeFMUstate``) capability.

    Returns
    -------
    Path
        ``out_path``. Model identifier ``LinearLag``; variables :data:`LINEAR_LAG_VARIABLES`.

    Raises
    ------
    FMUError
        pythonfmu failed (its output is in the message).
    """
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tag = hashlib.sha256((_LAG_IMPL + _LAG_ENTRY).encode()).hexdigest()[:12]
    impl = f"linear_lag_slave_{tag}"
    with tempfile.TemporaryDirectory(prefix="building_sway_lag_") as tmp:
        tmp = Path(tmp)
        src = tmp / "src"
        src.mkdir()
        (src / f"{impl}.py").write_text(_LAG_IMPL)
        script = src / f"linear_lag_{tag}.py"
        script.write_text(_LAG_ENTRY.format(impl=impl))
        # a fresh interpreter: pythonfmu leaves the script in the builder's sys.modules
        proc = subprocess.run(
            [sys.executable, "-c", _PYTHONFMU_BUILD, str(script), str(src / f"{impl}.py"),
             str(tmp / "out"), "1" if can_get_and_set_state else "0"],
            cwd=tmp, capture_output=True, text=True)
        built = tmp / "out" / "LinearLag.fmu"
        if proc.returncode != 0 or not built.is_file():
            raise FMUError(f"pythonfmu failed to build the LinearLag FMU:\n{proc.stdout}"
                           f"{proc.stderr}")
        shutil.copyfile(built, out_path)
    return out_path


# --- C probe ------------------------------------------------------------------------------------

_PROBE_C = r"""
/* Probe FMU (building_sway.testing.probe_fmus): FMI 2.0 co-simulation, a first-order lag that
 * can fail on purpose. Needs only the C library and fmi2_min.h (shipped with it). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_min.h" /* the FMI 2.0 types (building_sway/fmu/shim) */

#define EXPORT __attribute__((visibility("default")))

enum { VR_A, VR_K, VR_X0, VR_MAX_STEP, VR_U, VR_Y, VR_FAIL_TIME, N_REAL };
enum { VR_FAIL_STATUS = N_REAL, VR_N_STEPS };

typedef struct {
    double r[N_REAL]; /* r[VR_Y] is the state x */
    int fail_status;
    int n_steps;
    double time;
    int failed;
} State;

typedef struct {
    State s;
    char name[256];
    fmi2CallbackFunctions cb;
} Instance;

static void say(Instance *m, fmi2Status status, const char *category, const char *text) {
    if (m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->name, status, category, "%s", text);
}

static void defaults(State *s) {
    memset(s, 0, sizeof *s);
    s->r[VR_A] = 1.0;
    s->r[VR_K] = 1.0;
    s->r[VR_FAIL_TIME] = 1e300;
    s->fail_status = 3;
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    return fmi2OK;
}

EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                                     const fmi2CallbackFunctions *cb, fmi2Boolean visible,
                                     fmi2Boolean loggingOn) {
    if (type != fmi2CoSimulation || !guid || strcmp(guid, PROBE_GUID) != 0) return NULL;
    Instance *m = calloc(1, sizeof *m);
    if (!m) return NULL;
    snprintf(m->name, sizeof m->name, "%s", name ? name : "probe");
    if (cb) m->cb = *cb;
    defaults(&m->s);
    return m;
}

EXPORT void fmi2FreeInstance(fmi2Component c) { free(c); }

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol,
                                      fmi2Real start, fmi2Boolean stopDef, fmi2Real stop) {
    ((Instance *)c)->s.time = start;
    return fmi2OK;
}
EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *m = c;
    if (!(m->s.r[VR_A] > 0.0)) {
        say(m, fmi2Error, "logStatusError", "parameter a must be > 0");
        return fmi2Error;
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
EXPORT fmi2Status fmi2Reset(fmi2Component c) { defaults(&((Instance *)c)->s); return fmi2OK; }

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Instance *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REAL) { say(m, fmi2Error, "logStatusError", "no such Real"); return fmi2Error; }
        v[i] = m->s.r[vr[i]];
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Instance *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REAL || vr[i] == VR_Y) {
            say(m, fmi2Error, "logStatusError", "not a settable Real");
            return fmi2Error;
        }
        m->s.r[vr[i]] = v[i];
        if (vr[i] == VR_X0) m->s.r[VR_Y] = v[i];
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    Instance *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_FAIL_STATUS) v[i] = m->s.fail_status;
        else if (vr[i] == VR_N_STEPS) v[i] = m->s.n_steps;
        else { say(m, fmi2Error, "logStatusError", "no such Integer"); return fmi2Error; }
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Instance *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != VR_FAIL_STATUS) { say(m, fmi2Error, "logStatusError", "no such Integer"); return fmi2Error; }
        m->s.fail_status = v[i];
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    return n ? fmi2Error : fmi2OK;
}
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    return n ? fmi2Error : fmi2OK;
}
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    return n ? fmi2Error : fmi2OK;
}
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) {
    return n ? fmi2Error : fmi2OK;
}

static fmi2Status no_state(Instance *m) {
    say(m, fmi2Error, "logStatusError", "this FMU cannot get or set its state");
    return fmi2Error;
}
EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Instance *m = c;
    if (!PROBE_CAN_GET_SET) return no_state(m);
    if (!*state) *state = malloc(sizeof(State));
    if (!*state) return fmi2Error;
    memcpy(*state, &m->s, sizeof(State));
    return fmi2OK;
}
EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    Instance *m = c;
    if (!PROBE_CAN_GET_SET) return no_state(m);
    memcpy(&m->s, state, sizeof(State));
    return fmi2OK;
}
EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    if (state && *state) { free(*state); *state = NULL; }
    return fmi2OK;
}
EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    if (!PROBE_CAN_GET_SET) return no_state(c);
    *size = sizeof(State);
    return fmi2OK;
}
EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte b[], size_t size) {
    if (!PROBE_CAN_GET_SET || size < sizeof(State)) return no_state(c);
    memcpy(b, state, sizeof(State));
    return fmi2OK;
}
EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size, fmi2FMUstate *state) {
    if (!PROBE_CAN_GET_SET || size < sizeof(State)) return no_state(c);
    if (!*state) *state = malloc(sizeof(State));
    if (!*state) return fmi2Error;
    memcpy(*state, b, sizeof(State));
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                               const fmi2ValueReference z[], size_t nz,
                                               const fmi2Real dz[], fmi2Real dv[]) {
    return fmi2Error;
}
EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                              const fmi2Integer order[], const fmi2Real v[]) {
    return fmi2Error;
}
EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                               const fmi2Integer order[], fmi2Real v[]) {
    return fmi2Error;
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *m = c;
    State *s = &m->s;
    char text[256];
    if (s->failed) {
        say(m, fmi2Error, "logStatusError", "the instance failed earlier");
        return fmi2Error;
    }
    double max_step = s->r[VR_MAX_STEP];
    if (max_step > 0.0 && h > max_step * (1.0 + 1e-12)) {
        snprintf(text, sizeof text, "step %.17g s is longer than max_step = %.17g s", h, max_step);
        say(m, fmi2Discard, "logStatusDiscard", text);
        return fmi2Discard;
    }
    double tf = s->r[VR_FAIL_TIME];
    int fail = t + h > tf;
    int status = s->fail_status;
    if (fail && status == fmi2Warning && t > tf) fail = 0; /* a warning only once */
    if (fail && status != fmi2Warning) {
        snprintf(text, sizeof text, "failing on purpose with status %d in the step [%.17g, %.17g] s "
                 "(fail_time = %.17g s)", status, t, t + h, tf);
        say(m, (fmi2Status)status, status == fmi2Discard ? "logStatusDiscard" :
            status == fmi2Error ? "logStatusError" : "logStatusFatal", text);
        if (status >= fmi2Error) s->failed = 1;
        return (fmi2Status)status;
    }
    double a = s->r[VR_A];
    s->r[VR_Y] = exp(-a * h) * s->r[VR_Y] + (-expm1(-a * h)) * s->r[VR_K] * s->r[VR_U] / a;
    s->time = t + h;
    s->n_steps += 1;
    if (fail) {
        snprintf(text, sizeof text, "warning on purpose in the step [%.17g, %.17g] s", t, t + h);
        say(m, fmi2Warning, "logStatusWarning", text);
        return fmi2Warning;
    }
    return fmi2OK;
}
EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) {
    if (k != fmi2DoStepStatus) return fmi2Discard;
    *v = fmi2OK;
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((Instance *)c)->s.time;
    return fmi2OK;
}
EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) {
    return fmi2Discard;
}
EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    return fmi2Discard;
}
EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) {
    return fmi2Discard;
}
"""

_PROBE_MD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Probe" guid="{guid}"
    description="First-order lag that can fail on purpose (building_sway.testing.probe_fmus)"
    generationTool="building_sway.testing.probe_fmus" variableNamingConvention="flat"
    numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Probe" needsExecutionTool="false"
      canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false"
      canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true"
      canGetAndSetFMUstate="{state}" canSerializeFMUstate="{state}"
      providesDirectionalDerivative="false"/>
  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="a" valueReference="0" causality="parameter" variability="fixed" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="2" causality="parameter" variability="fixed" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="max_step" valueReference="3" causality="parameter" variability="fixed" initial="exact"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="4" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="5" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="fail_time" valueReference="6" causality="parameter" variability="fixed" initial="exact"><Real start="1e300"/></ScalarVariable>
    <ScalarVariable name="fail_status" valueReference="7" causality="parameter" variability="fixed" initial="exact"><Integer start="3"/></ScalarVariable>
    <ScalarVariable name="n_steps" valueReference="8" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="6" dependencies=""/><Unknown index="9" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="6" dependencies="3"/><Unknown index="9" dependencies=""/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def _c_compiler() -> str:
    for candidate in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if candidate and shutil.which(candidate.split()[0]):
            return candidate
    raise FMUError("building the probe FMU needs a C compiler (none of $CC, cc, gcc, clang)")


def build_probe_fmu(out_path: str | os.PathLike, *, can_get_and_set_state: bool = True) -> Path:
    """Build the C probe FMU (model identifier ``Probe``; Linux only).

    Variables: :data:`LINEAR_LAG_VARIABLES` plus the parameters ``fail_time`` [s] (Real,
    default 1e300: never) and ``fail_status`` (Integer, default 3 = fmi2Error), and the
    Integer output ``n_steps`` (completed steps).

    Parameters
    ----------
    out_path : path
        The ``.fmu`` file to write.
    can_get_and_set_state : bool
        The ``canGetAndSetFMUstate`` capability; without it the state functions refuse with
        ``fmi2Error``.

    Raises
    ------
    FMUError
        Not Linux, no C compiler, or compilation failed.
    """
    if sys.platform != "linux":
        raise FMUError(f"the probe FMU is built for Linux only (this is {sys.platform})")
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    guid = "{" + str(uuid.uuid4()) + "}"
    state = "true" if can_get_and_set_state else "false"
    with tempfile.TemporaryDirectory(prefix="building_sway_probe_") as tmp:
        src = Path(tmp) / "probe.c"
        src.write_text(_PROBE_C)
        lib = Path(tmp) / "Probe.so"
        cmd = _c_compiler().split() + [
            "-shared", "-fPIC", "-O2", "-fvisibility=hidden", f"-I{SHIM_SOURCE_DIR}",
            f"-DPROBE_GUID=\"{guid}\"",
            f"-DPROBE_CAN_GET_SET={int(can_get_and_set_state)}", str(src), "-o", str(lib), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise FMUError(f"compiling the probe FMU failed:\n{proc.stdout}{proc.stderr}")
        with zipfile.ZipFile(out_path, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", _PROBE_MD.format(guid=guid, state=state))
            z.write(lib, "binaries/linux64/Probe.so")
            z.writestr("sources/probe.c", _PROBE_C)
            z.write(SHIM_SOURCE_DIR / "fmi2_min.h", "sources/fmi2_min.h")
    return out_path
