/* The part of a filter's source that the EKF (ekf.c) and the constant-gain filter (steady.c) share:
   the state's size, reset and init, the finiteness check of a result, the step (update then predict,
   each the filter's own) and the output-feedback law (the FILTER_COMMON placeholder). */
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
    s->rejected = 0;
}

void @PREFIX@_ekf_init(@PREFIX@_ekf_state *s) { @PREFIX@_ekf_reset(s, NULL, NULL); }

static int finite_all(const @PREFIX@_real *a, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(a[i])) return 0;
    return 1;
}

int @PREFIX@_ekf_step(@PREFIX@_ekf_state *s, const @PREFIX@_real y[NY], const @PREFIX@_real u_prev[2],
                      const @PREFIX@_real u[2], @PREFIX@_real estimate[NZ])
{
    int code;
    if (!finite_all(u, 2)) return @UPREFIX@_EKF_ERROR_INPUT;
    code = @PREFIX@_ekf_update(s, y, u_prev);
    if (code != @UPREFIX@_EKF_OK) return code;
    if (estimate) memcpy(estimate, s->z, sizeof s->z);
    return @PREFIX@_ekf_predict(s, u);
}
@OF_DEF@
