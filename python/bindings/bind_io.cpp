// Bindings for the fast path of the CSV readers (gbec.io._text.scan_block); see cpp/src/csv_scan.hpp.
#include <Python.h>

#include <memory>
#include <stdexcept>
#include <utility>

#include "bindings.hpp"
#include "csv_scan.hpp"

namespace gbec::python {
namespace {

/// A numpy array that owns `v` (no copy), of the given shape.
template <typename T>
py::array_t<T> owned_array(std::vector<T>&& v, std::vector<py::ssize_t> shape) {
  if (v.empty()) return py::array_t<T>(shape);
  auto heap = std::make_unique<std::vector<T>>(std::move(v));
  T* data = heap->data();
  py::capsule owner(heap.get(), [](void* ptr) { delete static_cast<std::vector<T>*>(ptr); });
  heap.release();
  return py::array_t<T>(shape, data, owner);
}

}  // namespace

void bind_io(py::module_& m) {
  m.def(
      "_scan_csv",
      [](const py::bytes& data, py::ssize_t start, std::int64_t first_line, const std::string& kinds,
         bool skip_comments, bool drop_trailing_empty, std::size_t max_field_chars) -> py::object {
        char* buffer = nullptr;
        Py_ssize_t size = 0;
        if (PyBytes_AsStringAndSize(data.ptr(), &buffer, &size) != 0) throw py::error_already_set();
        if (start < 0 || start > size) throw std::invalid_argument("_scan_csv: start is outside the data");
        detail::CsvScanOptions options;
        options.first_line = first_line;
        options.skip_comments = skip_comments;
        options.drop_trailing_empty = drop_trailing_empty;
        options.max_field_chars = max_field_chars;
        detail::CsvBlock b;
        {
          py::gil_scoped_release unlocked;  // `data` (immutable bytes) stays referenced by the caller
          b = detail::scan_csv(std::string_view(buffer + start, static_cast<std::size_t>(size - start)), kinds,
                               options);
        }
        if (!b.simple) return py::str(b.reason);
        const auto rows = static_cast<py::ssize_t>(b.lines.size());
        py::ssize_t nfloat = 0, nint = 0;
        for (char c : kinds) nfloat += c == 'f', nint += c == 'i';
        py::list texts;
        for (std::size_t k = 0; k < b.text_values.size(); ++k) {
          py::list values;
          for (const auto& v : b.text_values[k]) values.append(py::str(v));
          texts.append(py::make_tuple(values, owned_array(std::move(b.text_codes[k]), {rows})));
        }
        return py::make_tuple(owned_array(std::move(b.lines), {rows}), owned_array(std::move(b.floats), {rows, nfloat}),
                              owned_array(std::move(b.float_status), {rows, nfloat}),
                              owned_array(std::move(b.ints), {rows, nint}),
                              owned_array(std::move(b.int_status), {rows, nint}), texts);
      },
      py::arg("data"), py::arg("start"), py::arg("first_line"), py::arg("kinds"), py::arg("skip_comments") = false,
      py::arg("drop_trailing_empty") = false, py::arg("max_field_chars") = 256,
      "Internal: the rows of a plain CSV block, data[start:], read in one pass (gbec.io._text.scan_block).\n"
      "kinds has one character per column: '-' skip, 'f' float, 'i' int, 's' text. Returns (lines (N,),\n"
      "floats (N, F), float_status (N, F), ints (N, I), int_status (N, I), [(values, codes (N,)) per text\n"
      "column]), a status 0 for a number, 1 empty, 2 anything else; or a str saying why the block is not\n"
      "one it reads exactly as the careful path (a quote, a byte beyond ASCII, a row of another width, ...).");
}

}  // namespace gbec::python
