/*
 * lqr_cli.c - run the firmware's LQR, saturation, duty and J on a CSV (host tool).
 *
 * usage: lqr_cli K_X K_XDOT K_PHI K_PHIDOT Q_X Q_XDOT Q_PHI Q_PHIDOT R U_MAX < in.csv
 * in:  lines "x_m,xdot_mps,phi_rad,phidot_radps,dt_s"
 * out: lines "u_raw,u_sat,duty,forward,J" (J accumulated from 0 with the saturated u; the duty
 *      carries its rounding from line to line, as the firmware does from iteration to iteration)
 */
#include <stdio.h>
#include <stdlib.h>

#include "lqr.h"

int main(int argc, char **argv)
{
    if (argc != 11) {
        fprintf(stderr, "usage: lqr_cli K_X K_XDOT K_PHI K_PHIDOT Q_X Q_XDOT Q_PHI Q_PHIDOT R U_MAX\n");
        return 2;
    }
    float v[10];
    for (int i = 0; i < 10; i++) {
        v[i] = strtof(argv[i + 1], NULL);
    }
    const lqr_gains_t k = {v[0], v[1], v[2], v[3]};
    const lqr_weights_t w = {v[4], v[5], v[6], v[7], v[8]};
    const float u_max = v[9];
    const float duty64_per_n = 16320.0f / u_max;
    float j = 0.0f;
    int16_t residual64 = 0;
    char line[256];
    while (fgets(line, sizeof line, stdin)) {
        lqr_state_t s;
        float dt;
        if (sscanf(line, "%f,%f,%f,%f,%f", &s.x_m, &s.xdot_mps, &s.phi_rad, &s.phidot_radps,
                   &dt) != 5) {
            continue;
        }
        const uint8_t with_x = k.k_x != 0.0f || k.k_xdot != 0.0f || w.q_x != 0.0f || w.q_xdot != 0.0f;
        const float u = lqr_u(&k, &s, with_x);
        const float u_sat = lqr_saturate(u, u_max);
        uint8_t fwd;
        const uint8_t duty = lqr_duty(u_sat, duty64_per_n, &residual64, &fwd);
        j += lqr_cost_rate(&w, &s, u_sat, with_x) * dt;
        printf("%.9g,%.9g,%u,%u,%.9g\n", u, u_sat, (unsigned)duty, (unsigned)fwd, j);
    }
    return 0;
}
