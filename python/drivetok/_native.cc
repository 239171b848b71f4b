// drivetok._native: the pybind11 bindings of the host library (python/drivetok/__init__.py
// wraps them). The Tokenizer runs host/frame_tokenizer.h with the GIL released; a C-contiguous
// float32 array of the model input shape is read in place (no conversion, one copy into the
// arena), anything else is converted once by numpy. read_tokens parses a .dtt with the same
// validating reader as every tool (host/token_file.h).
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <cstring>
#include <vector>

#include "host/frame_tokenizer.h"
#include "host/provenance.h"
#include "host/rig_file.h"
#include "host/token_file.h"
#include "python/drivetok/_native.h"

namespace py = pybind11;
using namespace dtrt;

namespace dtpy {
namespace {

using F32Array = py::array_t<float, py::array::c_style | py::array::forcecast>;
using U8Array = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>;

py::dict provenance_dict(const TokenProvenance& p, uint32_t camera_valid) {
  py::dict d;
  d["source"] = token_source_name(p.source);
  d["clock"] = token_clock_name(p.clock);
  d["precision"] = model_precision_name(p.precision);
  d["sample_id"] = std::string(p.sample_id);
  d["model_sha256"] = sha256_text(p.model_sha256);
  d["rig_sha256"] = sha256_text(p.rig_sha256);
  py::list cams;
  for (uint32_t c = 0; c < p.n_cams; ++c) {
    py::dict cam;
    cam["name"] = std::string(p.cams[c].name);
    cam["timestamp_ns"] = p.cams[c].timestamp_ns;
    cam["valid"] = ((camera_valid >> c) & 1u) != 0;
    cams.append(cam);
  }
  d["cameras"] = cams;
  return d;
}

// (tokens [32, 32, C] as stored, header dict, provenance dict or None for versions 1 and 2)
py::tuple read_tokens(const std::string& path) {
  TokenFileHeader h;
  TokenProvenance p;
  std::vector<uint8_t> data;
  check(read_token_file(path, &h, &data, 0, &p));
  const auto dt = static_cast<DType>(h.dtype);
  py::dtype type = dt == DType::kF32 ? py::dtype::of<float>() : dt == DType::kI8 ? py::dtype::of<int8_t>()
                                                                                  : py::dtype::of<uint16_t>();
  py::array tokens(type, {h.grid_h, h.grid_w, h.channels});
  std::memcpy(tokens.mutable_data(), data.data(), data.size());
  py::dict head;
  head["version"] = h.version;
  head["frame_id"] = h.frame_id;
  head["capture_timestamp_ns"] = h.capture_timestamp_ns;
  head["camera_valid"] = h.camera_valid;
  head["dtype"] = dt == DType::kF32 ? "f32" : dt == DType::kI8 ? "int8" : "bf16";
  head["scale"] = h.scale;
  head["frame_ok"] = h.frame_ok != 0;
  py::object prov = p.n_cams ? py::object(provenance_dict(p, h.camera_valid)) : py::object(py::none());
  return py::make_tuple(tokens, head, prov);
}

class Tokenizer {
 public:
  Tokenizer(const std::string& model, const std::string& rig_path, int threads, const std::string& kernels) {
    Rig rig;
    check(load_rig_file(rig_path, &rig));
    check(tok_.open(model, rig, threads, kernels));
    rig_ = rig;
  }
  py::tuple input_shape() const {
    const ModelConfig& c = tok_.config();
    return py::make_tuple(c.n_cams, 3, c.img_h, c.img_w);
  }
  py::tuple token_shape() const { return py::make_tuple(32, 32, tok_.config().c_tok); }
  std::vector<std::string> cameras() const {
    std::vector<std::string> out;
    for (uint32_t c = 0; c < rig_.n_cams; ++c) out.emplace_back(rig_.cams[c].name);
    return out;
  }

  py::array_t<float> run(const F32Array& input) {
    const ModelConfig& c = tok_.config();
    const std::vector<py::ssize_t> want = {c.n_cams, 3, c.img_h, c.img_w};
    if (input.ndim() != 4 || !std::equal(want.begin(), want.end(), input.shape()))
      throw py::value_error("images: want float32 [" + std::to_string(c.n_cams) + ", 3, " + std::to_string(c.img_h) +
                            ", " + std::to_string(c.img_w) + "] (the model input) or a list of HxWx3 uint8 images");
    py::array_t<float> out({py::ssize_t{32}, py::ssize_t{32}, static_cast<py::ssize_t>(c.c_tok)});
    const float* in = input.data();
    float* t = out.mutable_data();
    Status s;
    {
      py::gil_scoped_release nogil;
      s = tok_.run(in, t);
    }
    check(s);
    return out;
  }

  py::array_t<float> run_rgb(const std::vector<U8Array>& images) {
    std::vector<RgbFrame> frames;
    for (size_t i = 0; i < images.size(); ++i) {
      const U8Array& a = images[i];
      if (a.ndim() != 3 || a.shape(2) != 3)
        throw py::value_error("image " + std::to_string(i) + ": want uint8 [H, W, 3] (RGB), got " +
                              std::to_string(a.ndim()) + " dimensions");
      frames.push_back({a.data(), static_cast<uint32_t>(a.shape(1)), static_cast<uint32_t>(a.shape(0))});
    }
    py::array_t<float> out({py::ssize_t{32}, py::ssize_t{32}, static_cast<py::ssize_t>(tok_.config().c_tok)});
    float* t = out.mutable_data();
    Status s;
    {
      py::gil_scoped_release nogil;
      s = tok_.run_rgb(frames.data(), frames.size(), t);
    }
    check(s);
    return out;
  }

  std::string model_sha256() const { return sha256_text(tok_.model_sha256()); }
  std::string rig_sha256() const { return sha256_text(tok_.rig_sha256()); }
  std::string precision() const { return model_precision_name(static_cast<uint32_t>(tok_.precision())); }

 private:
  FrameTokenizer tok_;
  Rig rig_;
};

}  // namespace
}  // namespace dtpy

PYBIND11_MODULE(_native, m) {
  m.doc() = "DriveTok-RT host library bindings (use the drivetok package)";
  static py::exception<dtpy::Error> error(m, "Error", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const dtpy::Error& e) {
      PyErr_SetString(error.ptr(), e.what());
    }
  });
  py::class_<dtpy::Tokenizer>(m, "Tokenizer")
      .def(py::init<const std::string&, const std::string&, int, const std::string&>(), py::arg("model"),
           py::arg("rig"), py::arg("threads") = 1, py::arg("kernels") = "auto")
      .def("run", &dtpy::Tokenizer::run, py::arg("input"))
      .def("run_rgb", &dtpy::Tokenizer::run_rgb, py::arg("images"))
      .def_property_readonly("input_shape", &dtpy::Tokenizer::input_shape)
      .def_property_readonly("token_shape", &dtpy::Tokenizer::token_shape)
      .def_property_readonly("cameras", &dtpy::Tokenizer::cameras)
      .def_property_readonly("model_sha256", &dtpy::Tokenizer::model_sha256)
      .def_property_readonly("rig_sha256", &dtpy::Tokenizer::rig_sha256)
      .def_property_readonly("precision", &dtpy::Tokenizer::precision);
  m.def("read_tokens", &dtpy::read_tokens, py::arg("path"));
  dtpy::bind_dataset(m);
}
