// Shared helpers of the nanobind binding. Each binding file is compiled
// twice (float and double core); sd_real says which.
#pragma once
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstddef>
#include <cstring>
#include <stdexcept>

extern "C" {
#include "strapdown.h"
}

namespace nb = nanobind;

template <typename T> using In2 = nb::ndarray<const T, nb::ndim<2>, nb::c_contig, nb::device::cpu>;
template <typename T> using In1 = nb::ndarray<const T, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<nb::numpy, sd_real>;
using OutU8 = nb::ndarray<nb::numpy, unsigned char>;

// A fresh C-contiguous numpy array owned by Python.
template <typename T> inline nb::ndarray<nb::numpy, T> new_array(size_t rows, size_t cols, T **data)
{
    size_t count = cols ? rows * cols : rows;
    T *p = new T[count ? count : 1];
    nb::capsule owner(p, [](void *v) noexcept { delete[] static_cast<T *>(v); });
    *data = p;
    if (cols == 0) {
        size_t shape[1] = {rows};
        return nb::ndarray<nb::numpy, T>(p, 1, shape, owner);
    }
    size_t shape[2] = {rows, cols};
    return nb::ndarray<nb::numpy, T>(p, 2, shape, owner);
}

// The outputs of one batch filter run: q (N,4), flags (N,) and, for the
// filters with a gyro-bias state, bias (N,3); o / b / fl are what C fills.
struct FilterOut {
    sd_real *o = nullptr, *b = nullptr; // declared first: the arrays below set them
    unsigned char *fl = nullptr;
    Out q, bias;
    OutU8 flags;
    FilterOut(size_t n, bool with_bias)
        : q(new_array<sd_real>(n, 4, &o)), flags(new_array<unsigned char>(n, 0, &fl))
    {
        if (with_bias)
            bias = new_array<sd_real>(n, 3, &b);
    }
    nb::tuple tuple() const
    {
        return b ? nb::make_tuple(q, bias, flags) : nb::make_tuple(q, flags);
    }
};

// A filter's state between calls (a log in chunks) as opaque bytes: the C
// structs are plain data. The blob must come from the same filter and build.
template <class T> nb::bytes state_bytes(const T &f)
{
    return nb::bytes(reinterpret_cast<const char *>(&f), sizeof(T));
}

template <class T> void state_from(T &f, const nb::bytes &b, const char *name)
{
    if (b.size() != sizeof(T))
        throw std::invalid_argument(std::string(name) + ": state has " + std::to_string(b.size()) +
                                    " bytes, expected " + std::to_string(sizeof(T)) +
                                    " (a state from another filter or precision)");
    std::memcpy(&f, b.c_str(), sizeof(T));
}

inline void check_rows(const In2<sd_real> &a, size_t n, size_t cols, const char *name)
{
    if (a.shape(0) != n || a.shape(1) != cols)
        throw std::invalid_argument(std::string(name) + ": expected shape (" + std::to_string(n) +
                                    ", " + std::to_string(cols) + ")");
}

inline void check_len(const In1<sd_real> &a, size_t n, const char *name)
{
    if (a.shape(0) != n)
        throw std::invalid_argument(std::string(name) + ": expected length " + std::to_string(n));
}

// Row by row: an (N, IN) array into a new (N, OUT) one through f(in, out).
template <size_t IN, size_t OUT, class F>
inline Out map_rows(const In2<sd_real> &a, const char *name, F f)
{
    size_t n = a.shape(0);
    check_rows(a, n, IN, name);
    sd_real *o;
    auto out = new_array<sd_real>(n, OUT, &o);
    for (size_t k = 0; k < n; k++)
        f(a.data() + IN * k, o + OUT * k);
    return out;
}
