/* jaxsmc_replay.c: run the exported controller on recorded inputs (the check of `jaxsmc export`).
 * stdin: a count n (int64), then n records of 24 doubles: y[12]; the reference's position[3],
 * velocity[3], acceleration[3]; yaw, yaw rate, yaw acceleration. With the argument --state each
 * record is followed by the 34 doubles of a jsmc_state (its fields in order), which replace the
 * memory before the step. stdout: n records of U[4], omega_cmd[4] and the state after the step
 * (34). Without --state, jsmc_init runs on the first record and the memory is the step's own. */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "jaxsmc_ctrl.h"

#define NSTATE 34

int main(int argc, char **argv) {
    int given = argc > 1 && strcmp(argv[1], "--state") == 0;
    int64_t n;
    if (sizeof(jsmc_state) != NSTATE * sizeof(double)) return 2;
    if (fread(&n, sizeof n, 1, stdin) != 1) return 1;
    jsmc_state s;
    for (int64_t k = 0; k < n; k++) {
        double in[24], mem[NSTATE], out[8];
        if (fread(in, sizeof(double), 24, stdin) != 24) return 1;
        if (given && fread(mem, sizeof(double), NSTATE, stdin) != NSTATE) return 1;
        jsmc_ref r;
        for (int i = 0; i < 3; i++) {
            r.pos[i] = in[12 + i];
            r.vel[i] = in[15 + i];
            r.acc[i] = in[18 + i];
        }
        r.psi = in[21];
        r.dpsi = in[22];
        r.ddpsi = in[23];
        if (given) memcpy(&s, mem, sizeof s);
        else if (k == 0) jsmc_init(&s, in, &r);
        jsmc_step(&s, in, &r, out, out + 4);
        memcpy(mem, &s, sizeof s);
        if (fwrite(out, sizeof(double), 8, stdout) != 8 || fwrite(mem, sizeof(double), NSTATE, stdout) != NSTATE)
            return 1;
    }
    return 0;
}
