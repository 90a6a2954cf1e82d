/* The trivial native FMU's state (see trivial_model.c): POD, fixed size, no pointers. */
#ifndef TRIVIAL_MODEL_CONFIG_H
#define TRIVIAL_MODEL_CONFIG_H

typedef struct {
    double last_u;          /* the input the last step copied */
    long long steps;        /* model steps taken since initialisation */
} ModelState;

#endif
