// drivetok._native, datasets: a nuScenes-layout index (host/nuscenes_dataset.h), and the
// token-dataset writer split as host/token_dataset.h splits it, so that shards can be made in
// several processes (drivetok.batch) and still give dt-tokenize-dataset's bytes:
//   TokenDataset  the one manifest writer: opens (or resumes) OUT, records finished shards
//   ShardMaker    one model and dataset per worker process: makes shard k (GIL released)
// A shard record crosses processes as a plain dict (index, file, bytes, sha256, samples, bad).
#include <pybind11/stl.h>

#include <csignal>
#include <memory>

#include "host/dataset_tokenizer.h"
#include "host/host_runtime.h"
#include "host/provenance.h"
#include "host/rig_file.h"
#include "host/token_dataset.h"
#include "host/token_shard.h"
#include "python/drivetok/_native.h"

namespace py = pybind11;
using namespace dtrt;

namespace dtpy {
namespace {

volatile std::sig_atomic_t g_stop = 0;  // set by request_stop(): a shard being made is dropped

py::list bad_list(const std::vector<NuScenesBadSample>& bad) {
  py::list out;
  for (const NuScenesBadSample& b : bad) out.append(py::dict(py::arg("token") = b.token, py::arg("error") = b.error));
  return out;
}

py::dict record_dict(const ShardRecord& r) {
  return py::dict(py::arg("index") = r.index, py::arg("file") = r.file, py::arg("bytes") = r.bytes,
                  py::arg("sha256") = r.sha256, py::arg("samples") = r.samples, py::arg("bad") = bad_list(r.bad));
}

ShardRecord record_from(const py::dict& d) {
  ShardRecord r;
  r.index = d["index"].cast<uint32_t>();
  r.file = d["file"].cast<std::string>(), r.sha256 = d["sha256"].cast<std::string>();
  r.bytes = d["bytes"].cast<uint64_t>();
  r.samples = d["samples"].cast<std::vector<std::string>>();
  for (const py::handle b : d["bad"].cast<py::list>())
    r.bad.push_back({b["token"].cast<std::string>(), b["error"].cast<std::string>()});
  return r;
}

DType dtype_of(const std::string& name) {
  DType t;
  if (!parse_shard_dtype(name, &t)) throw py::value_error("dtype '" + name + "': want f32, bf16 or int8");
  return t;
}

struct Dataset {
  Dataset(const std::string& root, const std::string& table_dir, const std::string& rig_path) {
    Rig order;
    check(load_rig_file(rig_path, &order));
    check(open_nuscenes(root, table_dir, rig_camera_names(order), &index));
  }
  std::vector<std::string> samples() const {
    std::vector<std::string> out;
    for (const NuScenesSample& s : index.samples) out.push_back(s.token);
    return out;
  }
  NuScenesIndex index;
};

TokenDatasetOptions options(const std::string& out_dir, uint32_t shard_size, const std::string& dtype) {
  if (shard_size == 0) throw py::value_error("shard_size must be at least 1");
  TokenDatasetOptions o;
  o.out_dir = out_dir, o.shard_size = shard_size, o.dtype = dtype_of(dtype), o.stop = &g_stop;
  return o;
}

class TokenDataset {
 public:
  TokenDataset(std::shared_ptr<Dataset> d, const std::string& model_sha256, const std::string& precision,
               const std::string& out_dir, uint32_t shard_size, const std::string& dtype)
      : d_(std::move(d)), o_(options(out_dir, shard_size, dtype)) {
    check(open_token_dataset(d_->index, model_sha256, precision, o_, &m_));
  }
  uint32_t n_shards() const { return m_.n_shards; }
  std::vector<uint32_t> pending() const {
    std::vector<uint32_t> out;
    for (uint32_t k = 0; k < m_.n_shards; ++k)
      if (!find_token_shard(m_, k)) out.push_back(k);
    return out;
  }
  bool record(const py::dict& r) {
    const ShardRecord rec = record_from(r);
    if (rec.index >= m_.n_shards) throw py::value_error("shard index " + std::to_string(rec.index) + " out of range");
    const bool fresh = !find_token_shard(m_, rec.index);
    check(record_token_shard(o_.out_dir, rec, &m_));
    return fresh;
  }
  py::list bad() const {
    std::vector<NuScenesBadSample> all = m_.bad;
    for (const ShardRecord& r : m_.shards) all.insert(all.end(), r.bad.begin(), r.bad.end());
    return bad_list(all);
  }
  void cleanup() const { remove_stale_temporaries(o_.out_dir); }
  size_t samples_listed() const {
    size_t n = 0;
    for (const ShardRecord& r : m_.shards) n += r.samples.size();
    return n;
  }

 private:
  std::shared_ptr<Dataset> d_;
  TokenDatasetOptions o_;
  TokenManifest m_;
};

class ShardMaker {
 public:
  ShardMaker(std::shared_ptr<Dataset> d, const std::string& model, int threads, const std::string& kernels,
             const std::string& out_dir, uint32_t shard_size, const std::string& dtype)
      : d_(std::move(d)), o_(options(out_dir, shard_size, dtype)) {
    DatasetTokenizerOptions to;
    to.threads = threads, to.kernels = kernels;
    check(tok_.open(model, to));
  }
  // The record of shard k, or None when request_stop() interrupted it (nothing written).
  py::object make(uint32_t k) {
    ShardRecord r;
    bool interrupted = false;
    Status s;
    {
      py::gil_scoped_release nogil;
      s = make_token_shard(d_->index, &tok_, o_, k, &r, &interrupted);
    }
    check(s);
    return interrupted ? py::object(py::none()) : py::object(record_dict(r));
  }
  std::string model_sha256() const { return sha256_text(tok_.model_sha256()); }
  std::string precision() const { return model_precision_name(static_cast<uint32_t>(tok_.precision())); }

 private:
  std::shared_ptr<Dataset> d_;
  TokenDatasetOptions o_;
  DatasetTokenizer tok_;
};

// What a manifest names a model by, without planning a tokenizer (the manifest writer's side).
py::dict model_info(const std::string& path) {
  HostModel m;
  check(load_model(path, &m));
  uint8_t h[32];
  model_file_sha256(m.file, h);
  return py::dict(py::arg("sha256") = sha256_text(h),
                  py::arg("precision") = model_precision_name(static_cast<uint32_t>(model_precision(m.file))),
                  py::arg("c_tok") = m.file.config.c_tok);
}

}  // namespace

void bind_dataset(py::module_& m) {
  py::class_<Dataset, std::shared_ptr<Dataset>>(m, "Dataset")
      .def(py::init<const std::string&, const std::string&, const std::string&>(), py::arg("root"),
           py::arg("table_dir"), py::arg("rig"))
      .def_property_readonly("samples", &Dataset::samples)
      .def_property_readonly("bad", [](const Dataset& d) { return bad_list(d.index.bad); })
      .def_property_readonly("version_dir", [](const Dataset& d) { return d.index.version_dir; });
  py::class_<TokenDataset>(m, "TokenDataset")
      .def(py::init<std::shared_ptr<Dataset>, const std::string&, const std::string&, const std::string&, uint32_t,
                    const std::string&>(),
           py::arg("dataset"), py::arg("model_sha256"), py::arg("precision"), py::arg("out_dir"),
           py::arg("shard_size"), py::arg("dtype"))
      .def_property_readonly("n_shards", &TokenDataset::n_shards)
      .def("pending", &TokenDataset::pending)
      .def("record", &TokenDataset::record, py::arg("record"))
      .def("bad", &TokenDataset::bad)
      .def("remove_stale_temporaries", &TokenDataset::cleanup)
      .def("n_samples_listed", &TokenDataset::samples_listed);
  py::class_<ShardMaker>(m, "ShardMaker")
      .def(py::init<std::shared_ptr<Dataset>, const std::string&, int, const std::string&, const std::string&, uint32_t,
                    const std::string&>(),
           py::arg("dataset"), py::arg("model"), py::arg("threads"), py::arg("kernels"), py::arg("out_dir"),
           py::arg("shard_size"), py::arg("dtype"))
      .def("make", &ShardMaker::make, py::arg("index"))
      .def_property_readonly("model_sha256", &ShardMaker::model_sha256)
      .def_property_readonly("precision", &ShardMaker::precision);
  m.def("model_info", &model_info, py::arg("path"));
  m.def("request_stop", [] { g_stop = 1; }, "the shard being made stops before its next sample; nothing is written");
  m.def("clear_stop", [] { g_stop = 0; });
}

}  // namespace dtpy
