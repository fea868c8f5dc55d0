/* A minimal native FMI 2.0 co-simulation host: dlopen the plant and the controller FMU
 * (extracted folders), couple them Jacobi-style (orchestration/cosim/master.py "jacobi" with the
 * "exchange" initialization: at t_k read every output, set every input, step both from t_k)
 * and write the trace as CSV (time, plant outputs, controller outputs, torque_demand,
 * gear_request, road_grade). Inputs of one FMU named like an output of the other are
 * connected; torque_demand, gear_request and road_grade come from the command line. Only
 * libc and libdl: no Python anywhere (the test runs it under `env -i`).
 *
 *   native_host PLANT_DIR CONTROLLER_DIR OUT.csv --step H --stop T --torque-demand D
 *               [--shift AT:GEAR]... [--grade G] [--set plant.NAME=VALUE]...
 *
 * Exit status: 0 done, 1 an FMU call failed (status worse than fmi2Warning), 2 bad usage. */
#include <dlfcn.h>
#include <math.h>

#include "fmi2Functions.h"
#include "host_common.h"

typedef struct {
    const char *dir;
    char id[64], guid[80];
    void *lib;
    fmi2Component c;
    Ports ports;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2GetRealTYPE *get_real;
    fmi2GetIntegerTYPE *get_integer;
    fmi2DoStepTYPE *do_step;
} Fmu;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    char text[4096];
    va_list ap;
    (void)env;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    fprintf(stderr, "[%s] %d %s: %s\n", name, (int)status, category ? category : "", text);
}

static void *symbol(Fmu *f, const char *name) {
    void *s = dlsym(f->lib, name);
    if (!s) die(2, "%s: no symbol %s", f->id, name);
    return s;
}

static void load(Fmu *f, const char *dir) {
    char path[4096];
    f->dir = dir;
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    char *xml = read_file(path);
    const char *root = strstr(xml, "<fmiModelDescription");
    const char *cs = strstr(xml, "<CoSimulation");
    if (!root || !cs || !attribute(root, "guid", f->guid, sizeof f->guid) ||
        !attribute(cs, "modelIdentifier", f->id, sizeof f->id))
        die(2, "%s: not an FMI 2.0 co-simulation modelDescription", path);
    for (const char *p = strstr(xml, "<ScalarVariable"); p; p = strstr(p + 1, "<ScalarVariable")) {
        char type[16] = "";
        const char *t = strchr(p, '>') + 1; /* the type is the element inside: <Real …/> */
        while (*t && *t != '<') t++;
        sscanf(t + 1, "%15[A-Za-z]", type);
        add_var(&f->ports, p, type, path);
    }
    free(xml);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, f->id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) die(2, "dlopen %s: %s", path, dlerror());
    f->instantiate = symbol(f, "fmi2Instantiate");
    f->free_instance = symbol(f, "fmi2FreeInstance");
    f->setup = symbol(f, "fmi2SetupExperiment");
    f->enter = symbol(f, "fmi2EnterInitializationMode");
    f->exit_init = symbol(f, "fmi2ExitInitializationMode");
    f->terminate = symbol(f, "fmi2Terminate");
    f->set_real = symbol(f, "fmi2SetReal");
    f->set_integer = symbol(f, "fmi2SetInteger");
    f->set_boolean = symbol(f, "fmi2SetBoolean");
    f->get_real = symbol(f, "fmi2GetReal");
    f->get_integer = symbol(f, "fmi2GetInteger");
    f->do_step = symbol(f, "fmi2DoStep");
}

static void check(const Fmu *f, fmi2Status s, const char *call, double t) {
    if (s > fmi2Warning) die(1, "%s: %s at t = %.17g returned status %d", f->id, call, t, (int)s);
}

static void set_value(Fmu *f, const Var *v, double x, double t) {
    if (!strcmp(v->type, "Real")) {
        check(f, f->set_real(f->c, &v->vr, 1, &x), "fmi2SetReal", t);
    } else if (!strcmp(v->type, "Integer")) {
        fmi2Integer i = (fmi2Integer)x;
        check(f, f->set_integer(f->c, &v->vr, 1, &i), "fmi2SetInteger", t);
    } else if (!strcmp(v->type, "Boolean")) {
        fmi2Boolean b = x != 0.0;
        check(f, f->set_boolean(f->c, &v->vr, 1, &b), "fmi2SetBoolean", t);
    } else {
        die(2, "%s: %s: type %s is not supported", f->id, v->name, v->type);
    }
}

static void read_outputs(Fmu *f, double t) {
    Ports *ports = &f->ports;
    for (int k = 0; k < ports->n_out; k++) {
        const Var *v = &ports->vars[ports->out[k]];
        if (!strcmp(v->type, "Real")) {
            check(f, f->get_real(f->c, &v->vr, 1, &ports->y[k]), "fmi2GetReal", t);
        } else {
            fmi2Integer i;
            check(f, f->get_integer(f->c, &v->vr, 1, &i), "fmi2GetInteger", t);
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

static void record(FILE *out, double t, const Fmu *p, const Fmu *c, const Driver *d, int request) {
    write_outputs(out, t, &p->ports, &c->ports);
    fprintf(out, ",%.17g,%d,%.17g\n", d->demand, request, d->grade);
}

int main(int argc, char **argv) {
    if (argc < 4) die(2, "usage: native_host PLANT_DIR CONTROLLER_DIR OUT.csv --step H --stop T "
                         "--torque-demand D [--shift AT:GEAR]... [--grade G] [--set fmu.NAME=V]...");
    static Fmu plant, controller;
    Options o = {.h = 1e-4, .stop = 1.0};
    for (int k = 4; k < argc; k++) {
        const char *a = argv[k], *v = k + 1 < argc ? argv[k + 1] : NULL;
        if (!v) die(2, "%s needs a value", a);
        if (!common_option(&o, a, v)) die(2, "unknown option %s", a);
        k++;
    }
    Driver d = o.d;
    double h = o.h, stop = o.stop;
    load(&plant, argv[1]);
    load(&controller, argv[2]);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    Fmu *fmus[2] = {&plant, &controller};
    const char *roles[2] = {"plant", "controller"};
    long n = lround(stop / h);
    const double t0 = 0.0;
    for (int j = 0; j < 2; j++) {
        Fmu *f = fmus[j];
        char resources[4200];
        snprintf(resources, sizeof resources, "file://%s/resources", f->dir);
        f->c = f->instantiate(roles[j], fmi2CoSimulation, f->guid, resources, &cb, fmi2False,
                              fmi2True);
        if (!f->c) die(1, "%s: fmi2Instantiate returned NULL", f->id);
        check(f, f->setup(f->c, fmi2False, 0.0, t0, fmi2True, stop), "fmi2SetupExperiment", t0);
        check(f, f->enter(f->c), "fmi2EnterInitializationMode", t0);
        for (int k = 0; k < o.n_sets; k++) {
            const Var *v;
            double value;
            if (set_for(&f->ports, f->id, o.sets[k], roles[j], &v, &value))
                set_value(f, v, value, t0);
        }
        if (j == 1) /* the plant's outputs at t0 reach the controller (exchange) */
            set_inputs(&controller, &plant, &d, gear_request(&d, t0), t0);
        check(f, f->exit_init(f->c), "fmi2ExitInitializationMode", t0);
        read_outputs(f, t0);
    }
    FILE *out = fopen(argv[3], "w");
    if (!out) die(2, "cannot write %s", argv[3]);
    write_output_names(out, &plant.ports, &controller.ports);
    fprintf(out, ",torque_demand,gear_request,road_grade\n");
    int request = gear_request(&d, t0);
    record(out, t0, &plant, &controller, &d, request);
    for (long k = 0; k < n; k++) {
        double t = t0 + (double)k * h;
        request = gear_request(&d, t);
        set_inputs(&plant, &controller, &d, request, t);
        set_inputs(&controller, &plant, &d, request, t);
        check(&plant, plant.do_step(plant.c, t, h, fmi2True), "fmi2DoStep", t);
        check(&controller, controller.do_step(controller.c, t, h, fmi2True), "fmi2DoStep", t);
        read_outputs(&plant, t);
        read_outputs(&controller, t);
        record(out, t0 + (double)(k + 1) * h, &plant, &controller, &d, request);
    }
    fclose(out);
    for (int j = 0; j < 2; j++) {
        check(fmus[j], fmus[j]->terminate(fmus[j]->c), "fmi2Terminate", stop);
        fmus[j]->free_instance(fmus[j]->c);
        dlclose(fmus[j]->lib);
    }
    return 0;
}
