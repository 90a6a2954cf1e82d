/* Mutation fuzz of the plant core's CSV reader: every text sits in a heap block of exactly its
 * length (no NUL after it), so AddressSanitizer catches any read past it. Built and run by
 * tests/test_native_plant_core.py. Usage: bp_csv_fuzz [iterations]. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "bp_csv.h"
static unsigned long long st = 88172645463325252ULL;
static unsigned rnd(void){ st ^= st << 13; st ^= st >> 7; st ^= st << 17; return (unsigned)st; }
int main(int argc, char **argv){
    int iters = argc > 1 ? atoi(argv[1]) : 50000;
    (void)argv;
    const char *seeds[] = {"s,curvature\n0,0\n100,0.005\n", "t,vx\r\n0,1\r\n1,2", "0,0,1\n# c\n\n5,6,0.5\n", "a,b\n1e3,-2.5E-2\n"};
    const char alpha[] = "0123456789,.-+eE#\n\r \tx\0s";
    static double out[3 * 64]; bp_csv_info info; char why[200]; long ok = 0, bad = 0; int it;
    for (it = 0; it < iters; it++) {
        const char *s = seeds[rnd() % 4]; size_t n = strlen(s), len, i; char *buf;
        char tmp[256]; size_t m = 0;
        for (i = 0; i < n && m < 250; i++) {
            unsigned r = rnd() % 16;
            if (r == 0) continue;                               /* delete */
            if (r == 1) tmp[m++] = alpha[rnd() % (sizeof alpha - 1)]; /* insert */
            if (r == 2) { tmp[m++] = alpha[rnd() % (sizeof alpha - 1)]; continue; } /* replace */
            tmp[m++] = s[i];
        }
        len = m;
        buf = malloc(len ? len : 1);
        memcpy(buf, tmp, len);
        if (bp_csv_parse(buf, len, 1 + (int)(rnd() % 3), out, 1 + (int)(rnd() % 64), &info, why, 1 + rnd() % 200) == 0) ok++; else bad++;
        free(buf);
    }
    printf("fuzz: %ld accepted, %ld refused, no memory error\n", ok, bad);
    return 0;
}
