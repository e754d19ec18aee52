// Binding of the streaming Allan engine (src/sd_allan.h). The C core takes
// caller memory; here each channel group owns a std::vector of it, and the
// groups run on their own threads (the core has no global state).
#include "common.h"

#include <nanobind/stl/vector.h>
#include <nanobind/stl/tuple.h>

#include <cstdint>
#include <cstdlib>
#include <memory>
#include <new>
#include <cmath>
#include <thread>
#include <vector>

#ifdef __linux__
#include <sys/mman.h>
#endif

extern "C" {
#include "sd_allan.h"
}

namespace
{

using InF64 = nb::ndarray<const double, nb::ndim<2>, nb::c_contig, nb::device::cpu>;

// Engine memory: anonymous pages, transparent huge pages where the kernel
// allows them (tens of MB of ring otherwise cost ~10^4 page faults).
struct Mem {
    void *base = nullptr;
    size_t bytes = 0;
    double *p = nullptr;
    explicit Mem(size_t n)
    {
        const size_t huge = size_t(2) << 20;
        bytes = n * sizeof(double) + huge;
#ifdef __linux__
        base = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
        if (base == MAP_FAILED)
            throw std::bad_alloc();
        uintptr_t a = (reinterpret_cast<uintptr_t>(base) + huge - 1) & ~(uintptr_t)(huge - 1);
        p = reinterpret_cast<double *>(a);
#ifdef MADV_HUGEPAGE
        madvise(p, n * sizeof(double), MADV_HUGEPAGE);
#endif
#else
        base = std::malloc(bytes);
        if (!base)
            throw std::bad_alloc();
        p = static_cast<double *>(base);
#endif
    }
    ~Mem()
    {
#ifdef __linux__
        munmap(base, bytes);
#else
        std::free(base);
#endif
    }
    Mem(const Mem &) = delete;
    Mem &operator=(const Mem &) = delete;
};

struct Group {
    size_t c0, nc;
    std::unique_ptr<Mem> mem; // not zeroed: sd_allan_init sets what it reads
    size_t len;
    sd_allan a;
};

class Engine
{
  public:
    Engine(const Engine &) = delete;
    Engine &operator=(const Engine &) = delete;
    Engine(size_t channels, std::vector<size_t> m, size_t block, size_t fine_max, size_t batch,
           size_t threads)
        : channels_(channels), m_(std::move(m))
    {
        if (channels < 1 || m_.empty() || block < 1)
            throw std::invalid_argument("allan: need >= 1 channel, >= 1 cluster size, block >= 1");
        size_t g = threads < 1 ? 1 : (threads > channels ? channels : threads);
        for (size_t i = 0; i < g; i++) {
            size_t c0 = channels * i / g, c1 = channels * (i + 1) / g;
            groups_.push_back(Group{c0, c1 - c0, nullptr, 0, {}});
        }
        for (auto &gr : groups_) {
            sd_allan_config cfg{gr.nc, m_.size(), m_.data(), block, fine_max, batch};
            size_t need = sd_allan_mem(&cfg);
            if (need == 0)
                throw std::invalid_argument("allan: cluster sizes must ascend and those above "
                                            "fine_max be multiples of the block");
            gr.mem.reset(new Mem(need));
            gr.len = need;
            if (sd_allan_init(&gr.a, &cfg, gr.mem->p, gr.len) != SD_OK)
                throw std::invalid_argument("allan: init failed");
        }
    }

    void push(const InF64 &x)
    {
        if (x.shape(1) != channels_)
            throw std::invalid_argument("allan: expected " + std::to_string(channels_) +
                                        " columns");
        const double *p = x.data();
        size_t n = x.shape(0);
        std::vector<int> st(groups_.size(), SD_OK);
        bool bad = false;
        {
            nb::gil_scoped_release nogil;
            // each group checks its own columns; with several groups a chunk
            // refused by one must not be kept by another: check it whole first
            if (groups_.size() > 1)
                for (size_t i = 0; i < n * channels_; i++)
                    if (!std::isfinite(p[i])) {
                        bad = true;
                        n = 0;
                        break;
                    }
            auto work = [&](size_t i) {
                st[i] = sd_allan_push(&groups_[i].a, p + groups_[i].c0, n, channels_);
            };
            if (groups_.size() == 1 || n < 4096) {
                for (size_t i = 0; i < groups_.size(); i++)
                    work(i);
            } else {
                std::vector<std::thread> th;
                for (size_t i = 1; i < groups_.size(); i++)
                    th.emplace_back(work, i);
                work(0);
                for (auto &t : th)
                    t.join();
            }
        }
        for (int s : st)
            bad = bad || s != SD_OK;
        if (bad)
            throw std::invalid_argument("allan: non-finite value (NaN or inf) in the input");
    }

    // (sumsq (T, C), avar (T, C), count (T,))
    nb::tuple result() const
    {
        size_t T = m_.size();
        double *s, *v, *n;
        auto sumsq = new_array<double>(T, channels_, &s);
        auto avar = new_array<double>(T, channels_, &v);
        auto count = new_array<double>(T, 0, &n);
        std::vector<double> bs, bv;
        for (const auto &gr : groups_) {
            bs.assign(T * gr.nc, 0.0);
            bv.assign(T * gr.nc, 0.0);
            sd_allan_result(&gr.a, bs.data(), bv.data());
            for (size_t t = 0; t < T; t++)
                for (size_t c = 0; c < gr.nc; c++) {
                    s[t * channels_ + gr.c0 + c] = bs[t * gr.nc + c];
                    v[t * channels_ + gr.c0 + c] = bv[t * gr.nc + c];
                }
        }
        for (size_t t = 0; t < T; t++)
            n[t] = (double)sd_allan_count(&groups_[0].a, t);
        return nb::make_tuple(sumsq, avar, count);
    }

    uint64_t samples() const
    {
        return sd_allan_samples(&groups_[0].a);
    }

    size_t mem_bytes() const
    {
        size_t b = 0;
        for (const auto &gr : groups_)
            b += gr.len * sizeof(double);
        return b;
    }

  private:
    size_t channels_;
    std::vector<size_t> m_;
    std::vector<Group> groups_;
};

} // namespace

void bind_allan(nb::module_ &m)
{
    nb::class_<Engine>(m, "Allan", "Streaming overlapping Allan variance (sd_allan.h)")
        .def(nb::init<size_t, std::vector<size_t>, size_t, size_t, size_t, size_t>(),
             nb::arg("channels"), nb::arg("m"), nb::arg("block") = 1024,
             nb::arg("fine_max") = (size_t)-1 / 8, nb::arg("batch") = 16, nb::arg("threads") = 1)
        .def("push", &Engine::push, nb::arg("x"), "Feed (n, channels) float64 rows")
        .def("result", &Engine::result, "(sumsq (T,C), avar (T,C), count (T,)) so far")
        .def_prop_ro("samples", &Engine::samples)
        .def_prop_ro("mem_bytes", &Engine::mem_bytes);

    m.def(
        "allan_mem_doubles",
        [](size_t channels, std::vector<size_t> mm, size_t block, size_t fine_max, size_t batch) {
            sd_allan_config cfg{channels, mm.size(), mm.data(), block, fine_max, batch};
            return sd_allan_mem(&cfg);
        },
        nb::arg("channels"), nb::arg("m"), nb::arg("block"), nb::arg("fine_max"), nb::arg("batch"),
        "Doubles of memory one engine needs (0: invalid configuration)");
}
