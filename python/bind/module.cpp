// The extension module: _core32 (float core) or _core64 (double core), the
// same source compiled twice. Each concept binds itself from its own file.
#include "common.h"

void bind_filters(nb::module_ &m);
void bind_mekf(nb::module_ &m);
void bind_allan(nb::module_ &m);

NB_MODULE(SD_MODULE_NAME, m)
{
    m.doc() = "Strapdown C core (see src/); float or double per module";
    nb::register_exception_translator([](const std::exception_ptr &p, void *) {
        try {
            std::rethrow_exception(p);
        } catch (const std::invalid_argument &e) {
            PyErr_SetString(PyExc_ValueError, e.what());
        }
    });
    bind_filters(m);
    bind_mekf(m);
    bind_allan(m);
}
