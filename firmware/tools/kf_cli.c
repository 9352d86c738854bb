/*
 * kf_cli.c - run the firmware's Kalman filter on a CSV (host tool for tests).
 *
 * usage: kf_cli Q_ANGLE Q_BIAS R < in.csv > out.csv
 * in:  lines "acc_angle_deg,gyro_rate_dps,dt_s" (a non-numeric header is skipped)
 * out: lines "angle_deg,bias_dps,p00,p01,p10,p11" after each step, %.9g
 * The filter starts at angle 0, bias 0, P = 0, as kf_reset(0, 0) does.
 */
#include <stdio.h>
#include <stdlib.h>

#include "kalman.h"

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: kf_cli Q_ANGLE Q_BIAS R < in.csv\n");
        return 2;
    }
    kf_t kf;
    kf_tune(&kf, strtof(argv[1], NULL), strtof(argv[2], NULL), strtof(argv[3], NULL));
    kf_reset(&kf, 0.0f, 0.0f);
    char line[256];
    while (fgets(line, sizeof line, stdin)) {
        float z, rate, dt;
        if (sscanf(line, "%f,%f,%f", &z, &rate, &dt) != 3) {
            continue; /* header or blank line */
        }
        kf_step(&kf, z, rate, dt);
        float p[3];
        kf_covariance(&kf, p);
        printf("%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n", kf.angle_deg, kf.bias_dps, p[0], p[1], p[1],
               p[2]);
    }
    return 0;
}
