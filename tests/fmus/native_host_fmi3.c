/* A minimal native FMI 3.0 co-simulation host (the FMI 3 counterpart of native_host.c, for
 * valgrind): dlopen the plant and the controller FMU (extracted folders), couple them
 * Jacobi-style (at t_k read every output, set every input, step both from t_k) and write
 * the trace as CSV (time, plant outputs, controller outputs). With --state-at K, after step
 * K both FMUs' states go through the whole FMU-state API (get, serialized size, serialize,
 * free, deserialize, set, free) before the run continues, so that the trace shows whether
 * the round trip changed anything. Only libc and libdl.
 *
 *   native_host_fmi3 PLANT_DIR CONTROLLER_DIR OUT.csv --step H --stop T --torque-demand D
 *                    [--shift AT:GEAR]... [--grade G] [--state-at K] [--platform TUPLE]
 *                    [--set plant.NAME=VALUE]...
 *
 * Exit status: 0 done, 1 an FMU call failed (status worse than fmi3Warning), 2 bad usage. */
#include <dlfcn.h>

#include "fmi3Functions.h"
#include "host_common.h"

typedef struct {
    const char *dir;
    char id[64], token[80];
    void *lib;
    fmi3Instance c;
    Ports ports;
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3TerminateTYPE *terminate;
    fmi3SetFloat64TYPE *set_float64;
    fmi3SetInt32TYPE *set_int32;
    fmi3GetFloat64TYPE *get_float64;
    fmi3GetInt32TYPE *get_int32;
    fmi3DoStepTYPE *do_step;
    fmi3GetFMUStateTYPE *get_state;
    fmi3SetFMUStateTYPE *set_state;
    fmi3FreeFMUStateTYPE *free_state;
    fmi3SerializedFMUStateSizeTYPE *state_size;
    fmi3SerializeFMUStateTYPE *serialize;
    fmi3DeserializeFMUStateTYPE *deserialize;
} Fmu;

static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message) {
    fprintf(stderr, "[%s] %d %s: %s\n", (const char *)env, (int)status,
            category ? category : "", message);
}

static void *symbol(Fmu *f, const char *name) {
    void *s = dlsym(f->lib, name);
    if (!s) die(2, "%s: no symbol %s", f->id, name);
    return s;
}

static void load(Fmu *f, const char *dir, const char *platform) {
    char path[4096];
    f->dir = dir;
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    char *xml = read_file(path);
    const char *root = strstr(xml, "<fmiModelDescription");
    const char *cs = strstr(xml, "<CoSimulation");
    char *vars = strstr(xml, "<ModelVariables");
    char *end = vars ? strstr(vars, "</ModelVariables>") : NULL;
    if (!root || !cs || !end || !attribute(root, "instantiationToken", f->token, sizeof f->token) ||
        !attribute(cs, "modelIdentifier", f->id, sizeof f->id))
        die(2, "%s: not an FMI 3.0 co-simulation modelDescription", path);
    *end = '\0';
    /* the variables are the elements <Float64 …>, <Int32 …>, <Boolean …> of ModelVariables */
    for (const char *p = strchr(vars + 1, '<'); p; p = strchr(p + 1, '<')) {
        char type[16];
        if (sscanf(p + 1, "%15[A-Za-z0-9]", type) != 1 || type[0] == '/') continue;
        if (strcmp(type, "Float64") && strcmp(type, "Int32") && strcmp(type, "Boolean")) continue;
        add_var(&f->ports, p, type, path);
    }
    free(xml);
    snprintf(path, sizeof path, "%s/binaries/%s/%s.so", dir, platform, f->id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) die(2, "dlopen %s: %s", path, dlerror());
    f->instantiate = symbol(f, "fmi3InstantiateCoSimulation");
    f->free_instance = symbol(f, "fmi3FreeInstance");
    f->enter = symbol(f, "fmi3EnterInitializationMode");
    f->exit_init = symbol(f, "fmi3ExitInitializationMode");
    f->terminate = symbol(f, "fmi3Terminate");
    f->set_float64 = symbol(f, "fmi3SetFloat64");
    f->set_int32 = symbol(f, "fmi3SetInt32");
    f->get_float64 = symbol(f, "fmi3GetFloat64");
    f->get_int32 = symbol(f, "fmi3GetInt32");
    f->do_step = symbol(f, "fmi3DoStep");
    f->get_state = symbol(f, "fmi3GetFMUState");
    f->set_state = symbol(f, "fmi3SetFMUState");
    f->free_state = symbol(f, "fmi3FreeFMUState");
    f->state_size = symbol(f, "fmi3SerializedFMUStateSize");
    f->serialize = symbol(f, "fmi3SerializeFMUState");
    f->deserialize = symbol(f, "fmi3DeserializeFMUState");
}

static void check(const Fmu *f, fmi3Status s, const char *call, double t) {
    if (s > fmi3Warning) die(1, "%s: %s at t = %.17g returned status %d", f->id, call, t, (int)s);
}

static void set_value(Fmu *f, const Var *v, double x, double t) {
    if (!strcmp(v->type, "Float64")) {
        check(f, f->set_float64(f->c, &v->vr, 1, &x, 1), "fmi3SetFloat64", t);
    } else if (!strcmp(v->type, "Int32")) {
        fmi3Int32 i = (fmi3Int32)x;
        check(f, f->set_int32(f->c, &v->vr, 1, &i, 1), "fmi3SetInt32", t);
    } else {
        die(2, "%s: %s: type %s is not supported", f->id, v->name, v->type);
    }
}

static void read_outputs(Fmu *f, double t) {
    Ports *ports = &f->ports;
    for (int k = 0; k < ports->n_out; k++) {
        const Var *v = &ports->vars[ports->out[k]];
        if (!strcmp(v->type, "Float64")) {
            check(f, f->get_float64(f->c, &v->vr, 1, &ports->y[k], 1), "fmi3GetFloat64", t);
        } else {
            fmi3Int32 i;
            check(f, f->get_int32(f->c, &v->vr, 1, &i, 1), "fmi3GetInt32", t);
            ports->y[k] = i;
        }
    }
}

static void set_inputs(Fmu *f, const Fmu *other, const Driver *d, int request, double t) {
    for (int k = 0; k < f->ports.n_in; k++) {
        const Var *v = &f->ports.vars[f->ports.in[k]];
        double x;
        if (!output_of(&other->ports, v->name, &x) && !external(d, v->name, request, &x))
            die(2, "%s: input %s is connected to nothing", f->id, v->name);
        set_value(f, v, x, t);
    }
}

/* The FMU state through every state function: what a master that stores states as bytes
 * (a checkpoint on disk, a process pool) does. */
static void state_round_trip(Fmu *f, double t) {
    fmi3FMUState state = NULL, back = NULL;
    size_t size = 0;
    check(f, f->get_state(f->c, &state), "fmi3GetFMUState", t);
    check(f, f->state_size(f->c, state, &size), "fmi3SerializedFMUStateSize", t);
    fmi3Byte *bytes = malloc(size);
    if (!bytes) die(2, "no memory");
    check(f, f->serialize(f->c, state, bytes, size), "fmi3SerializeFMUState", t);
    /* to a file, as a host that keeps states on disk does: under valgrind, a byte of the
     * image that the FMU left undefined (a struct's padding) is an error of this write */
    FILE *sink = fopen("/dev/null", "wb");
    if (!sink || fwrite(bytes, 1, size, sink) != size || fclose(sink) != 0)
        die(2, "cannot write the serialized state to /dev/null");
    check(f, f->free_state(f->c, &state), "fmi3FreeFMUState", t);
    check(f, f->deserialize(f->c, bytes, size, &back), "fmi3DeserializeFMUState", t);
    free(bytes);
    check(f, f->set_state(f->c, back), "fmi3SetFMUState", t);
    check(f, f->free_state(f->c, &back), "fmi3FreeFMUState", t);
}

static void record(FILE *out, double t, const Fmu *p, const Fmu *c) {
    write_outputs(out, t, &p->ports, &c->ports);
    fputc('\n', out);
}

int main(int argc, char **argv) {
    if (argc < 4) die(2, "usage: native_host_fmi3 PLANT_DIR CONTROLLER_DIR OUT.csv --step H "
                         "--stop T --torque-demand D [--shift AT:GEAR]... [--grade G] "
                         "[--state-at K] [--platform TUPLE] [--set fmu.NAME=V]...");
    static Fmu plant, controller;
    Options o = {.h = 1e-4, .stop = 1.0};
    long state_at = -1;
    const char *platform = "x86_64-linux";
    for (int k = 4; k < argc; k++) {
        const char *a = argv[k], *v = k + 1 < argc ? argv[k + 1] : NULL;
        if (!v) die(2, "%s needs a value", a);
        if (!strcmp(a, "--state-at")) state_at = strtol(v, NULL, 10);
        else if (!strcmp(a, "--platform")) platform = v;
        else if (!common_option(&o, a, v)) die(2, "unknown option %s", a);
        k++;
    }
    Driver d = o.d;
    double h = o.h, stop = o.stop;
    load(&plant, argv[1], platform);
    load(&controller, argv[2], platform);
    Fmu *fmus[2] = {&plant, &controller};
    static char roles[2][16] = {"plant", "controller"};
    long n = (long)(stop / h + 0.5);
    const double t0 = 0.0;
    for (int j = 0; j < 2; j++) {
        Fmu *f = fmus[j];
        char resources[4200];
        snprintf(resources, sizeof resources, "%s/resources/", f->dir);
        f->c = f->instantiate(roles[j], f->token, resources, fmi3False, fmi3False, fmi3False,
                              fmi3False, NULL, 0, roles[j], log_message, NULL);
        if (!f->c) die(1, "%s: fmi3InstantiateCoSimulation returned NULL", f->id);
        check(f, f->enter(f->c, fmi3False, 0.0, t0, fmi3True, stop),
              "fmi3EnterInitializationMode", t0);
        for (int k = 0; k < o.n_sets; k++) {
            const Var *v;
            double value;
            if (set_for(&f->ports, f->id, o.sets[k], roles[j], &v, &value))
                set_value(f, v, value, t0);
        }
        if (j == 1) /* the plant's outputs at t0 reach the controller (exchange) */
            set_inputs(&controller, &plant, &d, gear_request(&d, t0), t0);
        check(f, f->exit_init(f->c), "fmi3ExitInitializationMode", t0);
        read_outputs(f, t0);
    }
    FILE *out = fopen(argv[3], "w");
    if (!out) die(2, "cannot write %s", argv[3]);
    write_output_names(out, &plant.ports, &controller.ports);
    fputc('\n', out);
    record(out, t0, &plant, &controller);
    for (long k = 0; k < n; k++) {
        double t = t0 + (double)k * h;
        int request = gear_request(&d, t);
        fmi3Boolean event, terminate, early;
        fmi3Float64 reached;
        set_inputs(&plant, &controller, &d, request, t);
        set_inputs(&controller, &plant, &d, request, t);
        for (int j = 0; j < 2; j++) {
            check(fmus[j], fmus[j]->do_step(fmus[j]->c, t, h, fmi3True, &event, &terminate,
                                            &early, &reached), "fmi3DoStep", t);
            if (event || terminate || early || reached != t + h)
                die(1, "%s: fmi3DoStep at t = %.17g: event %d, terminate %d, early return %d, "
                    "reached %.17g", fmus[j]->id, t, event, terminate, early, reached);
        }
        read_outputs(&plant, t);
        read_outputs(&controller, t);
        if (k + 1 == state_at)
            for (int j = 0; j < 2; j++) state_round_trip(fmus[j], t + h);
        record(out, t0 + (double)(k + 1) * h, &plant, &controller);
    }
    fclose(out);
    for (int j = 0; j < 2; j++) {
        check(fmus[j], fmus[j]->terminate(fmus[j]->c), "fmi3Terminate", stop);
        fmus[j]->free_instance(fmus[j]->c);
        dlclose(fmus[j]->lib);
    }
    return 0;
}
