// export_opcount.hpp -- a number type that counts its arithmetic, for the operation counts of an
// exported library's step (benchmarks/bench_export.py: the library compiled as C++ with
// -D<PREFIX>_REAL=opcount::Real and this header force-included). The values are doubles, so the
// step computes what the double build computes; only the counters are extra.
#ifndef EXPORT_OPCOUNT_HPP
#define EXPORT_OPCOUNT_HPP
#include <cmath>

namespace opcount {
struct Counts { unsigned long add, mul, div, sqrt, cmp, libm; };
inline Counts counts = {0, 0, 0, 0, 0, 0};

struct Real {
    double v;
    Real() : v(0.0) {}
    Real(double x) : v(x) {}
    Real(int x) : v(x) {}
    Real(long long x) : v((double)x) {}
    explicit operator double() const { return v; }
};
inline Real operator+(Real a, Real b) { ++counts.add; return Real(a.v + b.v); }
inline Real operator-(Real a, Real b) { ++counts.add; return Real(a.v - b.v); }
inline Real operator*(Real a, Real b) { ++counts.mul; return Real(a.v * b.v); }
inline Real operator/(Real a, Real b) { ++counts.div; return Real(a.v / b.v); }
inline Real operator-(Real a) { return Real(-a.v); }
inline Real &operator+=(Real &a, Real b) { ++counts.add; a.v += b.v; return a; }
inline Real &operator-=(Real &a, Real b) { ++counts.add; a.v -= b.v; return a; }
inline Real &operator*=(Real &a, Real b) { ++counts.mul; a.v *= b.v; return a; }
inline Real &operator/=(Real &a, Real b) { ++counts.div; a.v /= b.v; return a; }
inline bool operator<(Real a, Real b) { ++counts.cmp; return a.v < b.v; }
inline bool operator>(Real a, Real b) { ++counts.cmp; return a.v > b.v; }
inline bool operator<=(Real a, Real b) { ++counts.cmp; return a.v <= b.v; }
inline bool operator>=(Real a, Real b) { ++counts.cmp; return a.v >= b.v; }
inline bool operator==(Real a, Real b) { ++counts.cmp; return a.v == b.v; }
inline bool operator!=(Real a, Real b) { ++counts.cmp; return a.v != b.v; }
inline Real r_sqrt(Real a) { ++counts.sqrt; return Real(std::sqrt(a.v)); }
inline Real r_sin(Real a) { ++counts.libm; return Real(std::sin(a.v)); }
inline Real r_cos(Real a) { ++counts.libm; return Real(std::cos(a.v)); }
inline Real r_tan(Real a) { ++counts.libm; return Real(std::tan(a.v)); }
inline Real r_asin(Real a) { ++counts.libm; return Real(std::asin(a.v)); }
inline Real r_atan2(Real a, Real b) { ++counts.libm; return Real(std::atan2(a.v, b.v)); }
inline Real r_fmod(Real a, Real b) { ++counts.libm; return Real(std::fmod(a.v, b.v)); }
inline Real r_fabs(Real a) { return Real(std::fabs(a.v)); }
inline int r_isfinite(Real a) { ++counts.cmp; return std::isfinite(a.v) ? 1 : 0; }
}  // namespace opcount

#define R_SQRT opcount::r_sqrt
#define R_SIN opcount::r_sin
#define R_COS opcount::r_cos
#define R_TAN opcount::r_tan
#define R_ASIN opcount::r_asin
#define R_ATAN2 opcount::r_atan2
#define R_FMOD opcount::r_fmod
#define R_FABS opcount::r_fabs
#define R_ISFINITE opcount::r_isfinite
#endif
