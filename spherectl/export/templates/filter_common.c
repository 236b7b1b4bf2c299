/* The part of a filter's source that the EKF (ekf.c) and the constant-gain filter (steady.c) share:
   the state's size, reset and init, and the finiteness check of a result (the FILTER_COMMON placeholder). */
size_t @PREFIX@_ekf_state_size(void) { return sizeof(@PREFIX@_ekf_state); }

void @PREFIX@_ekf_reset(@PREFIX@_ekf_state *s, const @PREFIX@_real z0[NZ], const @PREFIX@_real P0[NZ * NZ])
{
    memcpy(s->z, z0 ? z0 : @PREFIX@_ekf_z0, sizeof s->z);
    memcpy(s->P, P0 ? P0 : @PREFIX@_ekf_P0, sizeof s->P);
    memset(s->innovation, 0, sizeof s->innovation);
    memcpy(s->S, @PREFIX@_ekf_R, sizeof s->S);
    s->nis = 0;
    s->u_last[0] = s->u_last[1] = 0;
    memset(s->pending, 0, sizeof s->pending);
    s->n_pending = 0;
    s->updates = 0;
    s->inflations = 0;
}

void @PREFIX@_ekf_init(@PREFIX@_ekf_state *s) { @PREFIX@_ekf_reset(s, NULL, NULL); }

static int finite_all(const @PREFIX@_real *a, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}
