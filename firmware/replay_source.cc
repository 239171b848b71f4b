#include "firmware/replay_source.h"

#include "firmware/camera_spec.h"

#include <dirent.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <string>

namespace dtrt {

namespace {

size_t align64(size_t n) { return (n + 63) / 64 * 64; }

bool is_dir(const char* path) {
  struct stat st;
  return ::stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

void sleep_until(uint64_t t_ns) {
  timespec ts;
  ts.tv_sec = static_cast<time_t>(t_ns / 1000000000ull);
  ts.tv_nsec = static_cast<long>(t_ns % 1000000000ull);
  clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr);
}

// Binary PPM (P6, maxval 255): header fields separated by whitespace and # comments.
bool parse_ppm(const std::vector<uint8_t>& f, uint32_t* w, uint32_t* h, size_t* data_at) {
  size_t i = 0;
  auto skip = [&]() {
    for (;;) {
      while (i < f.size() && (f[i] == ' ' || f[i] == '\t' || f[i] == '\n' || f[i] == '\r')) ++i;
      if (i < f.size() && f[i] == '#') {
        while (i < f.size() && f[i] != '\n') ++i;
        continue;
      }
      return;
    }
  };
  auto number = [&](uint32_t* out) {
    skip();
    uint64_t v = 0;
    size_t start = i;
    while (i < f.size() && f[i] >= '0' && f[i] <= '9' && v < 1000000) v = v * 10 + (f[i++] - '0');
    *out = static_cast<uint32_t>(v);
    return i > start;
  };
  if (f.size() < 2 || f[0] != 'P' || f[1] != '6') return false;
  i = 2;
  uint32_t maxval = 0;
  if (!number(w) || !number(h) || !number(&maxval) || maxval != 255) return false;
  if (i >= f.size()) return false;
  ++i;  // the single whitespace byte before the pixels
  *data_at = i;
  return f.size() - i >= static_cast<size_t>(*w) * *h * 3;
}

}  // namespace

ReplaySource::~ReplaySource() { stop(); }

Status ReplaySource::open_dtraw(const char* file) {
  DTRT_RETURN_IF_ERROR(reader_.open(file));
  const DtrawPlan& p = reader_.plan();
  layout_ = p.layout;
  record_bytes_ = p.header.frame_bytes;  // one buffer per frame; the record's padding is not read
  plane1_offset_ = p.header.plane1_offset;
  n_frames_ = p.frames;
  if (p.tail_bytes)
    std::fprintf(stderr, "warning: replay %s: the last %llu bytes are a partial frame (the recording was cut short); "
                 "replaying the %llu whole frames\n", file, static_cast<unsigned long long>(p.tail_bytes),
                 static_cast<unsigned long long>(p.frames));
  buffers_.assign(static_cast<size_t>(kReplayBuffers) * record_bytes_, 0);
  for (bool& u : in_use_) u = false;
  first_ = buffers_.data();
  return Status::Ok();
}

Status ReplaySource::open_ppm_dir(const char* dir) {
  DIR* d = opendir(dir);
  if (!d) return make_status(StatusCode::kIoError, "replay %s: cannot open the directory: %s", dir, std::strerror(errno));
  std::vector<std::string> names;
  while (dirent* e = readdir(d)) {
    const size_t n = std::strlen(e->d_name);
    if (n > 4 && std::strcmp(e->d_name + n - 4, ".ppm") == 0) names.emplace_back(e->d_name);
  }
  closedir(d);
  std::sort(names.begin(), names.end());
  if (names.empty()) return make_status(StatusCode::kInvalidArgument, "replay %s: no frames.dtraw and no .ppm files", dir);
  if (names.size() > 100000) return make_status(StatusCode::kInvalidArgument, "replay %s: too many files", dir);
  uint32_t w0 = 0, h0 = 0;
  for (size_t i = 0; i < names.size(); ++i) {
    const std::string path = std::string(dir) + "/" + names[i];
    FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return make_status(StatusCode::kIoError, "replay %s: %s", path.c_str(), std::strerror(errno));
    std::vector<uint8_t> bytes;
    uint8_t buf[65536];
    size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) bytes.insert(bytes.end(), buf, buf + n);
    std::fclose(f);
    uint32_t w, h;
    size_t at;
    if (!parse_ppm(bytes, &w, &h, &at))
      return make_status(StatusCode::kInvalidArgument, "replay %s: not a binary PPM (P6, maxval 255)", path.c_str());
    if (i == 0) {
      w0 = w, h0 = h;
      layout_ = ImageLayout();
      layout_.format = PixelFormat::kRGB24;
      layout_.width = w, layout_.height = h, layout_.stride[0] = 3 * w;
      Status s = validate_image_layout(layout_);
      if (!s.ok()) return make_status(s.code, "replay %s: %s", path.c_str(), s.message);
      record_bytes_ = align64(3u * w * h);
      if (static_cast<double>(record_bytes_) * static_cast<double>(names.size()) > 4.0e9)
        return make_status(StatusCode::kInvalidArgument, "replay %s: more than 4 GB of frames", dir);
      ppm_.assign(record_bytes_ * names.size(), 0);
    } else if (w != w0 || h != h0) {
      return make_status(StatusCode::kInvalidArgument, "replay %s: %ux%u, the first frame is %ux%u", path.c_str(), w, h, w0, h0);
    }
    std::memcpy(ppm_.data() + i * record_bytes_, bytes.data() + at, 3u * w * h);
  }
  from_ppm_ = true;
  n_frames_ = names.size();
  first_ = ppm_.data();
  return Status::Ok();
}

Status ReplaySource::open() {
  stop();
  if (is_dir(opts_.path)) {
    char f[256];
    std::snprintf(f, sizeof f, "%s/frames.dtraw", opts_.path);
    if (::access(f, R_OK) == 0) return open_dtraw(f);
    return open_ppm_dir(opts_.path);
  }
  return open_dtraw(opts_.path);
}

Status ReplaySource::start() {
  if (!first_) return make_status(StatusCode::kInvalidArgument, "replay %s: start before open", opts_.path);
  started_ = true;
  t0_ = monotonic_ns();
  period_ns_ = opts_.fps ? 1000000000ull / opts_.fps : 0;
  next_ = 0;
  return Status::Ok();
}

uint64_t ReplaySource::next_ready_ns() const {
  if (delivered_ >= opts_.stall_after || n_frames_ == 0 || (!opts_.loop && next_ >= n_frames_)) return UINT64_MAX;
  return period_ns_ ? t0_ + next_ * period_ns_ : 0;
}

FrameWait ReplaySource::next_frame(uint64_t deadline_ns, CameraFrame* frame, Status* error) {
  if (!started_) {
    if (error) *error = make_status(StatusCode::kInvalidArgument, "replay %s: not started", opts_.path);
    return FrameWait::kError;
  }
  if (n_frames_ == 0 || (!opts_.loop && next_ >= n_frames_)) return FrameWait::kEnd;
  uint64_t now = monotonic_ns();
  const uint64_t due = next_ready_ns();
  if (due > now) {
    if (due == UINT64_MAX || deadline_ns == 0 || due > deadline_ns) {
      if (deadline_ns > now) sleep_until(deadline_ns);
      return FrameWait::kTimeout;
    }
    sleep_until(due);
    now = monotonic_ns();
    if (now < due) return FrameWait::kTimeout;
  }
  uint64_t k = next_, stamp = now;
  if (period_ns_) {
    const uint64_t latest = (now - t0_) / period_ns_;
    if (latest > k) {
      stats.seq_gaps += latest - k;
      k = latest;
    }
    stamp = t0_ + k * period_ns_;
  }
  if (!opts_.loop && k >= n_frames_) {
    next_ = k;
    return FrameWait::kEnd;
  }
  if (!from_ppm_) return next_dtraw_frame(k, stamp, frame, error);
  fill_frame(first_ + (k % n_frames_) * record_bytes_, k, stamp, static_cast<int32_t>(k % n_frames_), frame);
  return FrameWait::kFrame;
}

FrameWait ReplaySource::next_dtraw_frame(uint64_t k, uint64_t stamp, CameraFrame* frame, Status* error) {
  int b = 0;
  while (b < kReplayBuffers && in_use_[b]) ++b;
  if (b == kReplayBuffers) {
    if (error) *error = make_status(StatusCode::kInternal, "replay %s: every frame buffer is held", opts_.path);
    return FrameWait::kError;
  }
  uint8_t* data = buffers_.data() + static_cast<size_t>(b) * record_bytes_;
  uint64_t recorded_ts = 0, recorded_seq = 0;
  const Status s = reader_.read_frame(k % n_frames_, data, record_bytes_, &recorded_ts, &recorded_seq);
  if (!s.ok()) {
    // The file shrank under us: count it, and play on with the whole frames it still has.
    ++stats.errors;
    (void)reader_.refresh();
    n_frames_ = reader_.plan().frames;
    if (error) *error = s;
    return n_frames_ == 0 ? FrameWait::kEnd : FrameWait::kError;
  }
  in_use_[b] = true;
  fill_frame(data, k, stamp, b, frame);
  frame->recorded = true, frame->recorded_ns = recorded_ts, frame->recorded_sequence = recorded_seq;
  return FrameWait::kFrame;
}

void ReplaySource::fill_frame(const uint8_t* data, uint64_t k, uint64_t stamp, int32_t buffer, CameraFrame* frame) {
  frame->image = ImageRef();
  frame->image.plane[0] = data;
  frame->image.bytes[0] = image_plane_bytes(layout_, 0);
  if (image_plane_count(layout_) > 1) {
    frame->image.plane[1] = data + plane1_offset_;
    frame->image.bytes[1] = image_plane_bytes(layout_, 1);
  }
  frame->timestamp_ns = stamp;
  frame->sequence = k;
  frame->recorded = false;  // a PPM directory has no capture times
  frame->buffer = buffer;
  next_ = k + 1;
  ++delivered_;
  ++stats.frames;
}

void ReplaySource::release(const CameraFrame& frame) {
  if (!from_ppm_ && frame.buffer >= 0 && frame.buffer < kReplayBuffers) in_use_[frame.buffer] = false;
}

void ReplaySource::stop() {
  reader_.close();
  started_ = false;
}

void ReplaySource::describe(char* buf, size_t n) const {
  char rate[24] = "on demand";
  if (opts_.fps) std::snprintf(rate, sizeof rate, "%u fps", opts_.fps);
  std::snprintf(buf, n, "replay %s (%s, %llu frames) %s %ux%u, %s%s", opts_.path, from_ppm_ ? "PPM files" : "raw dump",
                static_cast<unsigned long long>(n_frames_), pixel_format_name(layout_.format), layout_.width,
                layout_.height, rate, opts_.loop ? ", looping" : "");
}

Status make_replay_source(const CameraSpec& spec, const CameraContext&, std::unique_ptr<CameraSource>* out) {
  ReplayOptions o;
  std::snprintf(o.path, sizeof o.path, "%s", spec.arg);
  o.fps = spec.fps;
  o.loop = spec.loop;
  o.stall_after = spec.have_stall ? spec.stall_after : UINT64_MAX;
  out->reset(new ReplaySource(o));
  return Status::Ok();
}

}  // namespace dtrt
