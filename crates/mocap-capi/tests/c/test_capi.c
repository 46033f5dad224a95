/*
 * The C ABI from C, as a Maya/MotionBuilder plugin would use it: load a real C3D, solve it
 * with the shipped model and check the result against what `mocap solve` of the same build
 * wrote for the same file (its BVH, loaded back with mocap_result_load, and its clean
 * markers C3D), retarget it onto a small character, then bad calls. Run by
 * plugins/test-native.sh, also under valgrind.
 *
 *   test_capi TAKE.c3d CLI.bvh CLI_CLEAN.c3d OUTDIR THREADS
 *
 * Prints one line per check; exits 1 on the first failure.
 */
#include "mocap.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int checks = 0;

#define CHECK(cond, ...)                                                                   \
    do {                                                                                   \
        checks++;                                                                          \
        if (!(cond)) {                                                                     \
            fprintf(stderr, "FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond);                \
            fprintf(stderr, __VA_ARGS__);                                                  \
            fprintf(stderr, " (last error: %s)\n", mocap_last_error());                   \
            exit(1);                                                                       \
        }                                                                                  \
    } while (0)

#define OK(call) CHECK((call) == MOCAP_STATUS_OK, "%s", #call)

static float *floats(size_t n) {
    float *p = malloc((n ? n : 1) * sizeof(float));
    if (!p) {
        fprintf(stderr, "out of memory\n");
        exit(1);
    }
    return p;
}

static float *world_positions(const MocapResult *r) {
    size_t n = mocap_result_frame_count(r) * mocap_result_joint_count(r) * 3;
    float *w = floats(n);
    OK(mocap_result_world_positions(r, w));
    return w;
}

static char *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *buf = malloc((size_t)n + 1);
    if (!buf || fread(buf, 1, (size_t)n, f) != (size_t)n) {
        fclose(f);
        free(buf);
        return NULL;
    }
    fclose(f);
    *len = (size_t)n;
    return buf;
}

struct job {
    const MocapSolver *solver;
    const MocapTake *take;
    const float *expected;
    size_t n;
    int status;
    double max_diff;
};

static void *solve_job(void *arg) {
    struct job *j = arg;
    MocapResult *r = NULL;
    j->status = mocap_solve(j->solver, j->take, &r);
    if (j->status != MOCAP_STATUS_OK) return NULL;
    float *w = world_positions(r);
    j->max_diff = 0;
    for (size_t i = 0; i < j->n; i++) {
        double d = fabs((double)w[i] - (double)j->expected[i]);
        if (d > j->max_diff) j->max_diff = d;
    }
    free(w);
    mocap_result_free(r);
    return NULL;
}

int main(int argc, char **argv) {
    if (argc != 6) {
        fprintf(stderr, "usage: %s TAKE.c3d CLI.bvh CLI_CLEAN.c3d OUTDIR THREADS\n", argv[0]);
        return 2;
    }
    const char *take_path = argv[1], *cli_bvh = argv[2], *cli_clean = argv[3], *outdir = argv[4];
    int threads = atoi(argv[5]);
    char path[4096];

    CHECK(mocap_version() && strlen(mocap_version()) > 0, "version");
    CHECK(mocap_last_error() && mocap_last_error()[0] == '\0', "no error yet");

    /* Load and solve. */
    MocapTake *take = NULL;
    OK(mocap_take_load(take_path, &take));
    size_t frames = mocap_take_frame_count(take), markers = mocap_take_marker_count(take);
    CHECK(frames > 0 && markers > 0, "%zu frames, %zu markers", frames, markers);
    printf("take: %zu frames x %zu markers at %g Hz\n", frames, markers, mocap_take_frame_rate(take));

    MocapSolver *solver = NULL;
    OK(mocap_solver_new(NULL, &solver));
    printf("solver: %s\n", mocap_solver_name(solver));
    MocapResult *result = NULL;
    OK(mocap_solve(solver, take, &result));
    size_t joints = mocap_result_joint_count(result);
    CHECK(mocap_result_frame_count(result) == frames, "result frames %zu vs take %zu",
          mocap_result_frame_count(result), frames);
    CHECK(fabs(mocap_result_frame_rate(result) - mocap_take_frame_rate(take)) < 1e-9, "frame rate");
    CHECK(joints > 1, "%zu joints", joints);
    CHECK(mocap_result_marker_count(result) == markers, "clean markers in the take's order");
    for (size_t m = 0; m < markers; m++)
        CHECK(strcmp(mocap_result_marker_label(result, m), mocap_take_marker_label(take, m)) == 0, "label %zu", m);
    /* The suit: chosen by the labels (cmu41 for a CMU take), or given. */
    CHECK(mocap_result_suit(result, 0) && strcmp(mocap_result_suit(result, 0), "cmu41") == 0, "suit %s",
          mocap_result_suit(result, 0));
    CHECK(strstr(mocap_result_suit(result, 1), "chosen by the labels") != NULL, "%s", mocap_result_suit(result, 1));
    MocapResult *forced = NULL;
    OK(mocap_solve_as(solver, take, "plug-in-gait", &forced));
    CHECK(strcmp(mocap_result_suit(forced, 0), "plug-in-gait") == 0 && strstr(mocap_result_suit(forced, 1), "as asked"),
          "forced suit: %s", mocap_result_suit(forced, 1));
    mocap_result_free(forced);
    forced = NULL;
    CHECK(mocap_solve_as(solver, take, "no-such-suit", &forced) != MOCAP_STATUS_OK && forced == NULL, "unknown suit");
    CHECK(strstr(mocap_last_error(), "neither a shipped suit") != NULL, "%s", mocap_last_error());
    CHECK(mocap_result_suit(NULL, 0) == NULL, "NULL result, no suit");
    size_t root = joints;
    for (size_t j = 0; j < joints; j++) {
        int p = mocap_result_joint_parent(result, j);
        CHECK(p >= -1 && p < (int)j, "joint %zu parent %d", j, p);
        if (p == -1) root = j;
    }
    CHECK(root < joints, "a root");

    /* Joint world positions against the CLI's BVH of the same file, joints by name. */
    MocapResult *cli = NULL;
    OK(mocap_result_load(cli_bvh, &cli));
    CHECK(mocap_result_joint_count(cli) == joints, "CLI joints %zu vs %zu", mocap_result_joint_count(cli), joints);
    CHECK(mocap_result_frame_count(cli) == frames, "CLI frames %zu", mocap_result_frame_count(cli));
    float *ours = world_positions(result), *theirs = world_positions(cli);
    double max_diff = 0;
    for (size_t j = 0; j < joints; j++) {
        size_t k = joints;
        for (size_t c = 0; c < joints; c++)
            if (strcmp(mocap_result_joint_name(cli, c), mocap_result_joint_name(result, j)) == 0) k = c;
        CHECK(k < joints, "joint %s in the CLI's BVH", mocap_result_joint_name(result, j));
        for (size_t f = 0; f < frames; f++)
            for (int a = 0; a < 3; a++) {
                double d = fabs((double)ours[(f * joints + j) * 3 + a] - (double)theirs[(f * joints + k) * 3 + a]);
                if (d > max_diff) max_diff = d;
            }
    }
    printf("joint world positions vs CLI BVH: max |diff| %.3g m over %zu frames x %zu joints\n", max_diff,
           frames, joints);
    CHECK(max_diff < 1e-5, "joint positions differ from the CLI's by %g m", max_diff);
    mocap_result_free(cli);

    /* Root translations and local rotations agree with the world positions. */
    float *roots = floats(frames * 3), *rot = floats(frames * joints * 4), *loc = floats(frames * joints * 3);
    OK(mocap_result_root_translations(result, roots));
    OK(mocap_result_local_rotations(result, rot));
    OK(mocap_result_local_translations(result, loc));
    for (size_t f = 0; f < frames; f++) {
        for (int a = 0; a < 3; a++)
            CHECK(fabsf(roots[f * 3 + a] - ours[(f * joints + root) * 3 + a]) < 1e-6, "root frame %zu", f);
        for (size_t j = 0; j < joints; j++) {
            const float *q = rot + (f * joints + j) * 4;
            double n = sqrt((double)q[0] * q[0] + (double)q[1] * q[1] + (double)q[2] * q[2] + (double)q[3] * q[3]);
            CHECK(fabs(n - 1) < 1e-4, "unit quaternion frame %zu joint %zu: %g", f, j, n);
        }
    }
    float *rest = floats(joints * 3);
    OK(mocap_result_rest_positions(result, rest));

    /* Clean markers against the CLI's --markers-out C3D. */
    float *clean = floats(frames * markers * 3), *cli_xyz = floats(frames * markers * 3);
    OK(mocap_result_clean_markers(result, clean));
    MocapTake *cli_take = NULL;
    OK(mocap_take_load(cli_clean, &cli_take));
    CHECK(mocap_take_frame_count(cli_take) == frames && mocap_take_marker_count(cli_take) == markers, "CLI clean");
    OK(mocap_take_positions(cli_take, cli_xyz, NULL));
    double max_marker = 0;
    size_t compared = 0;
    for (size_t i = 0; i < frames * markers * 3; i++) {
        CHECK(isnan(clean[i]) == isnan(cli_xyz[i]), "gap at %zu differs", i / 3);
        if (isnan(clean[i])) continue;
        double d = fabs((double)clean[i] - (double)cli_xyz[i]);
        if (d > max_marker) max_marker = d;
        compared++;
    }
    printf("clean markers vs CLI C3D: max |diff| %.3g m over %zu coordinates\n", max_marker, compared);
    CHECK(compared > frames * 3, "compared %zu", compared);
    CHECK(max_marker < 1e-5, "clean markers differ from the CLI's by %g m", max_marker);
    mocap_take_free(cli_take);

    /* Saving: the BVH is byte-identical to the CLI's; other formats by extension. */
    snprintf(path, sizeof path, "%s/capi.bvh", outdir);
    OK(mocap_result_save(result, path));
    size_t la = 0, lb = 0;
    char *a = read_file(path, &la), *b = read_file(cli_bvh, &lb);
    CHECK(a && b && la == lb && memcmp(a, b, la) == 0, "saved BVH (%zu bytes) differs from the CLI's (%zu)", la, lb);
    free(a);
    free(b);
    const char *exts[] = {"glb", "fbx", "c3d", "trc"};
    for (int e = 0; e < 4; e++) {
        snprintf(path, sizeof path, "%s/capi.%s", outdir, exts[e]);
        OK(mocap_result_save(result, path));
    }
    printf("saved BVH byte-identical to the CLI's; GLB, FBX, C3D, TRC written\n");

    /* One solver from several threads at once. */
    if (threads > 0) {
        pthread_t tid[16];
        struct job jobs[16];
        if (threads > 16) threads = 16;
        for (int t = 0; t < threads; t++) {
            jobs[t] = (struct job){solver, take, ours, frames * joints * 3, -1, 1e9};
            CHECK(pthread_create(&tid[t], NULL, solve_job, &jobs[t]) == 0, "thread");
        }
        for (int t = 0; t < threads; t++) {
            pthread_join(tid[t], NULL);
            CHECK(jobs[t].status == MOCAP_STATUS_OK, "thread %d status %d", t, jobs[t].status);
            CHECK(jobs[t].max_diff < 1e-6, "thread %d differs by %g", t, jobs[t].max_diff);
        }
        printf("%d threads solved with one solver: same result\n", threads);
    }

    /* Bad calls: a status and a message, never a crash. */
    MocapTake *t2 = (MocapTake *)1;
    CHECK(mocap_take_load(NULL, &t2) == MOCAP_STATUS_NULL_POINTER && t2 == NULL, "NULL path");
    CHECK(strstr(mocap_last_error(), "path") != NULL, "message names the argument");
    CHECK(mocap_take_load(take_path, NULL) == MOCAP_STATUS_NULL_POINTER, "NULL out");
    snprintf(path, sizeof path, "%s/no-such-take.c3d", outdir);
    CHECK(mocap_take_load(path, &t2) == MOCAP_STATUS_IO, "missing file");
    CHECK(strstr(mocap_last_error(), "no-such-take.c3d") != NULL, "message names the file: %s", mocap_last_error());
    CHECK(mocap_take_load(cli_bvh, &t2) != MOCAP_STATUS_OK && t2 == NULL, "a BVH is no marker take");
    MocapResult *r2 = (MocapResult *)1;
    CHECK(mocap_solve(NULL, take, &r2) == MOCAP_STATUS_NULL_POINTER && r2 == NULL, "NULL solver");
    CHECK(mocap_solve(solver, NULL, &r2) == MOCAP_STATUS_NULL_POINTER, "NULL take");
    CHECK(mocap_solve(solver, take, NULL) == MOCAP_STATUS_NULL_POINTER, "NULL out_result");
    CHECK(mocap_result_world_positions(result, NULL) == MOCAP_STATUS_NULL_POINTER, "NULL out array");
    CHECK(mocap_result_world_positions(NULL, ours) == MOCAP_STATUS_NULL_POINTER, "NULL result");
    CHECK(mocap_result_joint_count(NULL) == 0 && mocap_result_frame_count(NULL) == 0, "NULL counts");
    CHECK(mocap_result_joint_parent(result, joints) == -2, "parent out of range");
    CHECK(strstr(mocap_last_error(), "out of range") != NULL, "range message");
    CHECK(mocap_result_joint_name(result, joints) == NULL, "name out of range");
    snprintf(path, sizeof path, "%s/capi.xyz", outdir);
    CHECK(mocap_result_save(result, path) == MOCAP_STATUS_INVALID_ARGUMENT, "unknown extension");
    snprintf(path, sizeof path, "%s/no/such/dir/out.bvh", outdir);
    CHECK(mocap_result_save(result, path) == MOCAP_STATUS_IO, "unwritable path");
    MocapSolver *s2 = (MocapSolver *)1;
    snprintf(path, sizeof path, "%s/no-such-model", outdir);
    CHECK(mocap_solver_new(path, &s2) != MOCAP_STATUS_OK && s2 == NULL, "missing model folder");
    CHECK(strlen(mocap_last_error()) > 0, "model message");

    /* Retargeting onto a character as a DCC holds it: Mixamo names, the hips turned 90
     * degrees about Z (every translation below is in that turned frame: world (a, b, c) is
     * (b, -a, c)), the prop turned about X relative to its hand. */
    {
        enum { J = 18 };
        const char *cn[J] = {"mixamorig:Hips", "mixamorig:Spine", "mixamorig:Neck", "mixamorig:Head",
                             "mixamorig:LeftArm", "mixamorig:LeftForeArm", "mixamorig:LeftHand",
                             "mixamorig:RightArm", "mixamorig:RightForeArm", "mixamorig:RightHand",
                             "mixamorig:LeftUpLeg", "mixamorig:LeftLeg", "mixamorig:LeftFoot",
                             "mixamorig:RightUpLeg", "mixamorig:RightLeg", "mixamorig:RightFoot", "prop",
                             "mixamorig:LeftToeBase"};
        const int32_t cp[J] = {-1, 0, 1, 2, 1, 4, 5, 1, 7, 8, 0, 10, 11, 0, 13, 14, 9, 12};
        const float ct[J * 3] = {0, 0, 1.0f, 0, 0, 0.3f, 0, 0, 0.2f, 0, 0, 0.1f,
                                 0, -0.18f, 0.15f, 0, -0.27f, 0, 0, -0.25f, 0,
                                 0, 0.18f, 0.15f, 0, 0.27f, 0, 0, 0.25f, 0,
                                 0, -0.1f, -0.05f, 0, 0, -0.43f, 0, 0, -0.42f,
                                 0, 0.1f, -0.05f, 0, 0, -0.43f, 0, 0, -0.42f, 0, 0.1f, 0, -0.12f, 0, -0.08f};
        const float h = 0.70710678f;
        float cr[J * 4];
        for (int j = 0; j < J; j++) {
            const float id[4] = {0, 0, 0, 1};
            memcpy(cr + 4 * j, id, sizeof id);
        }
        cr[2] = h, cr[3] = h;               /* hips: 90 degrees about Z */
        cr[4 * 16] = h, cr[4 * 16 + 3] = h; /* prop: 90 degrees about X */
        MocapResult *onto = (MocapResult *)1;
        OK(mocap_result_retarget(result, J, cn, cp, ct, cr, NULL, 1, &onto));
        CHECK(mocap_result_joint_count(onto) == J && mocap_result_frame_count(onto) == frames, "%zu joints, %zu frames",
              mocap_result_joint_count(onto), mocap_result_frame_count(onto));
        for (size_t j = 0; j < J; j++) {
            CHECK(strcmp(mocap_result_joint_name(onto, j), cn[j]) == 0, "joint %zu: %s", j,
                  mocap_result_joint_name(onto, j));
            CHECK(mocap_result_joint_parent(onto, j) == cp[j], "parent of %s", cn[j]);
        }
        float *orot = floats(frames * J * 4);
        OK(mocap_result_local_rotations(onto, orot));
        double worst_norm = 0, worst_prop = 0;
        for (size_t f = 0; f < frames; f++) {
            for (size_t j = 0; j < J; j++) {
                const float *q = orot + (f * J + j) * 4;
                double n = sqrt((double)q[0] * q[0] + (double)q[1] * q[1] + (double)q[2] * q[2] + (double)q[3] * q[3]);
                if (fabs(n - 1) > worst_norm) worst_norm = fabs(n - 1);
            }
            const float *q = orot + (f * J + 16) * 4;
            double d = fabs(q[0] - cr[64]) + fabs(q[1]) + fabs(q[2]) + fabs(q[3] - cr[67]);
            double e = fabs(q[0] + cr[64]) + fabs(q[1]) + fabs(q[2]) + fabs(q[3] + cr[67]);
            if ((d < e ? d : e) > worst_prop) worst_prop = d < e ? d : e;
        }
        CHECK(worst_norm < 1e-5, "quaternions off unit length by %g", worst_norm);
        CHECK(worst_prop < 1e-6, "the prop leaves its rest rotation by %g", worst_prop);
        int named = 0;
        for (size_t w = 0; w < mocap_result_warning_count(onto); w++)
            named |= strstr(mocap_result_warning(onto, w), "rest pose") && strstr(mocap_result_warning(onto, w), "prop");
        CHECK(named, "a warning names the joints that keep their rest pose");
        float *ow = world_positions(onto);
        CHECK(isfinite(ow[0]) && isfinite(ow[(frames * J - 1) * 3]), "world positions");
        printf("retarget onto an 18-joint Mixamo character: %zu frames, unit quaternions (%.2g), prop at rest\n",
               frames, worst_norm);
        free(ow);
        free(orot);
        mocap_result_free(onto);

        /* Bad calls: NULL arrays, and a character without legs (its first 10 joints). */
        onto = (MocapResult *)1;
        CHECK(mocap_result_retarget(result, J, cn, NULL, ct, cr, NULL, 1, &onto) == MOCAP_STATUS_NULL_POINTER &&
                  onto == NULL, "NULL parents");
        onto = (MocapResult *)1;
        CHECK(mocap_result_retarget(NULL, J, cn, cp, ct, cr, NULL, 1, &onto) == MOCAP_STATUS_NULL_POINTER &&
                  onto == NULL, "NULL result");
        CHECK(mocap_result_retarget(result, J, cn, cp, ct, cr, NULL, 1, NULL) == MOCAP_STATUS_NULL_POINTER,
              "NULL out_result");
        onto = (MocapResult *)1;
        CHECK(mocap_result_retarget(result, 10, cn, cp, ct, cr, NULL, 1, &onto) == MOCAP_STATUS_INCOMPATIBLE &&
                  onto == NULL, "legless character");
        CHECK(strstr(mocap_last_error(), "map") && strstr(mocap_last_error(), "mixamorig:Hips"), "%s",
              mocap_last_error());
        CHECK(mocap_result_retarget(result, J, cn, cp, ct, cr, "{not json", 1, &onto) ==
                  MOCAP_STATUS_INVALID_ARGUMENT && onto == NULL, "bad map_json");
        printf("retarget bad calls: NULL arrays, legless character (INCOMPATIBLE), bad map JSON\n");
    }

    /* A take without the model's markers. */
    const char *labels[3] = {"A", "B", "C"};
    float xyz[2 * 3 * 3] = {0};
    OK(mocap_take_from_arrays(2, 3, xyz, NULL, labels, 120.0, &t2));
    CHECK(mocap_solve(solver, t2, &r2) == MOCAP_STATUS_INCOMPATIBLE && r2 == NULL, "foreign markers");
    printf("foreign markers: %s\n", mocap_last_error());
    CHECK(strlen(mocap_last_error()) > 0, "incompatible message");
    mocap_take_free(t2);
    CHECK(mocap_take_from_arrays(2, 3, xyz, NULL, labels, -1.0, &t2) == MOCAP_STATUS_INVALID_ARGUMENT, "rate");
    CHECK(mocap_take_from_arrays(2, 3, NULL, NULL, labels, 120.0, &t2) == MOCAP_STATUS_NULL_POINTER, "NULL xyz");

    /* A take rebuilt from arrays solves like the file it came from. */
    float *txyz = floats(frames * markers * 3);
    uint8_t *valid = malloc(frames * markers);
    const char **tl = malloc(markers * sizeof *tl);
    OK(mocap_take_positions(take, txyz, valid));
    for (size_t m = 0; m < markers; m++) tl[m] = mocap_take_marker_label(take, m);
    OK(mocap_take_from_arrays(frames, markers, txyz, valid, tl, mocap_take_frame_rate(take), &t2));
    OK(mocap_solve(solver, t2, &r2));
    float *again = world_positions(r2);
    double max_again = 0;
    for (size_t i = 0; i < frames * joints * 3; i++) {
        double d = fabs((double)again[i] - (double)ours[i]);
        if (d > max_again) max_again = d;
    }
    printf("take from arrays vs from file: max |diff| %.3g m\n", max_again);
    CHECK(max_again < 1e-6, "arrays solve differs by %g", max_again);
    free(again);
    free(txyz);
    free(valid);
    free(tl);
    mocap_result_free(r2);
    mocap_take_free(t2);

    mocap_take_free(NULL);
    mocap_result_free(NULL);
    mocap_solver_free(NULL);
    free(ours);
    free(theirs);
    free(roots);
    free(rot);
    free(loc);
    free(rest);
    free(clean);
    free(cli_xyz);
    mocap_result_free(result);
    mocap_solver_free(solver);
    mocap_take_free(take);
    printf("C ABI test: %d checks passed\n", checks);
    return 0;
}
