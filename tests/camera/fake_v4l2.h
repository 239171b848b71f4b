// A fake V4L2 capture device behind the V4l2Syscalls seam of firmware/v4l2_source.h, for
// the paths a real driver cannot be made to take on demand: EINTR in the middle of
// VIDIOC_DQBUF and poll(), a stream that stalls, short buffers, buffers flagged
// V4L2_BUF_FLAG_ERROR, a device that disappears (ENODEV). Header-only; used by
// tests/unit/v4l2_source_test.cc and tests/camera/dt_test_loop_alloc_main.cc.
//
// Paths starting with "/fake/" open a fake device; anything else goes to the real
// system calls. The device's descriptor is a timerfd that fires once per frame period,
// so the frame loop's poll() over all cameras works on it unchanged. Frames: one per
// timer expiration (at most one ready per DQBUF call), stamped CLOCK_MONOTONIC now,
// pixel bytes (x + y + sequence) & 0xff so that tests can tell frames apart.
#pragma once
#include <linux/videodev2.h>
#include <sys/mman.h>
#include <sys/timerfd.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <map>
#include <string>
#include <vector>

#include "firmware/v4l2_source.h"

namespace dtrt {
namespace testing {

struct FakeDeviceConfig {
  bool mplane = false;
  std::vector<uint32_t> formats = {V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_NV12};
  uint32_t width = 64, height = 32;  // what S_FMT gives, whatever is asked
  uint32_t stride_pad = 0;           // extra bytes per row
  uint32_t max_buffers = 8;
  uint64_t period_ns = 5000000;      // a frame every 5 ms
  // Fault injection (call counts are 1-based; 0 = never).
  int eintr_every_dqbuf = 0;   // every Nth DQBUF call fails with EINTR
  int eintr_every_poll = 0;    // every Nth poll() fails with EINTR
  int short_every = 0;         // every Nth frame has bytesused = half
  int error_every = 0;         // every Nth frame carries V4L2_BUF_FLAG_ERROR
  uint64_t stall_after = UINT64_MAX;  // frames, then the device goes quiet
  int enodev_after = 0;        // DQBUF fails with ENODEV after N frames (unplugged)
};

class FakeV4l2 final : public V4l2Syscalls {
 public:
  struct Device {
    FakeDeviceConfig cfg;
    int fd = -1;
    uint32_t fourcc = 0, width = 0, height = 0, stride[2] = {0, 0}, sizeimage[2] = {0, 0}, planes = 1;
    std::vector<std::vector<uint8_t>> bufs;  // [buffer * planes + plane]
    std::vector<bool> queued;
    std::vector<uint32_t> queue_order;
    bool streaming = false;
    uint64_t sequence = 0, pending = 0;
    int dqbuf_calls = 0, poll_calls = 0;
    // What the tests check.
    int streamon = 0, streamoff = 0, closes = 0, mapped = 0, unmapped = 0, reqbufs_zero = 0;
    uint32_t fps_denominator = 0;
  };

  void add(const std::string& path, const FakeDeviceConfig& cfg) { configs_[path] = cfg; }
  Device* device(const std::string& path) {
    auto it = by_path_.find(path);
    return it == by_path_.end() ? nullptr : &devices_[it->second];
  }

  int open(const char* path, int flags) override {
    if (std::strncmp(path, "/fake/", 6) != 0) return V4l2Syscalls::open(path, flags);
    auto it = configs_.find(path);
    if (it == configs_.end()) {
      errno = ENOENT;
      return -1;
    }
    const int fd = timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC);
    if (fd < 0) return -1;
    Device& d = devices_[fd];
    const int keep_closes = by_path_.count(path) ? devices_[by_path_[path]].closes : 0;
    d = Device();
    d.cfg = it->second;
    d.fd = fd;
    d.closes = keep_closes;
    by_path_[path] = fd;
    return fd;
  }

  int close(int fd) override {
    auto it = devices_.find(fd);
    if (it == devices_.end()) return V4l2Syscalls::close(fd);
    ++it->second.closes;
    it->second.fd = -1;
    return ::close(fd);
  }

  void* mmap(void* addr, size_t length, int prot, int flags, int fd, off_t offset) override {
    auto it = devices_.find(fd);
    if (it == devices_.end()) return V4l2Syscalls::mmap(addr, length, prot, flags, fd, offset);
    Device& d = it->second;
    const size_t slot = static_cast<size_t>(offset) / kOffsetStep;
    if (slot >= d.bufs.size() || length > d.bufs[slot].size()) {
      errno = EINVAL;
      return MAP_FAILED;
    }
    ++d.mapped;
    return d.bufs[slot].data();
  }

  int munmap(void* addr, size_t length) override {
    for (auto& kv : devices_)
      for (auto& b : kv.second.bufs)
        if (b.data() == addr) {
          ++kv.second.unmapped;
          return 0;
        }
    return V4l2Syscalls::munmap(addr, length);
  }

  int poll(struct pollfd* fds, nfds_t n, int timeout_ms) override {
    for (nfds_t i = 0; i < n; ++i) {
      auto it = devices_.find(fds[i].fd);
      if (it != devices_.end() && it->second.cfg.eintr_every_poll &&
          ++it->second.poll_calls % it->second.cfg.eintr_every_poll == 0) {
        errno = EINTR;
        return -1;
      }
    }
    return V4l2Syscalls::poll(fds, n, timeout_ms);
  }

  int ioctl(int fd, unsigned long req, void* arg) override {
    auto it = devices_.find(fd);
    if (it == devices_.end()) return V4l2Syscalls::ioctl(fd, req, arg);
    Device& d = it->second;
    switch (req) {
      case VIDIOC_QUERYCAP: {
        auto* c = static_cast<v4l2_capability*>(arg);
        std::memset(c, 0, sizeof *c);
        std::strcpy(reinterpret_cast<char*>(c->driver), "fake");
        std::strcpy(reinterpret_cast<char*>(c->card), "fake camera");
        c->device_caps = (d.cfg.mplane ? V4L2_CAP_VIDEO_CAPTURE_MPLANE : V4L2_CAP_VIDEO_CAPTURE) | V4L2_CAP_STREAMING;
        c->capabilities = c->device_caps | V4L2_CAP_DEVICE_CAPS;
        return 0;
      }
      case VIDIOC_ENUM_FMT: {
        auto* f = static_cast<v4l2_fmtdesc*>(arg);
        if (f->type != type(d) || f->index >= d.cfg.formats.size()) return fail(EINVAL);
        f->pixelformat = d.cfg.formats[f->index];
        return 0;
      }
      case VIDIOC_G_FMT:
      case VIDIOC_S_FMT: {
        auto* f = static_cast<v4l2_format*>(arg);
        if (f->type != type(d)) return fail(EINVAL);
        if (req == VIDIOC_S_FMT) {
          const uint32_t want = d.cfg.mplane ? f->fmt.pix_mp.pixelformat : f->fmt.pix.pixelformat;
          bool offered = false;
          for (uint32_t x : d.cfg.formats) offered = offered || x == want;
          d.fourcc = offered ? want : d.cfg.formats[0];
          d.width = d.cfg.width, d.height = d.cfg.height;
          layout(&d);
        } else if (!d.fourcc) {
          d.fourcc = d.cfg.formats[0];
          d.width = d.cfg.width, d.height = d.cfg.height;
          layout(&d);
        }
        std::memset(&f->fmt, 0, sizeof f->fmt);
        if (d.cfg.mplane) {
          f->fmt.pix_mp.pixelformat = d.fourcc;
          f->fmt.pix_mp.width = d.width, f->fmt.pix_mp.height = d.height;
          f->fmt.pix_mp.num_planes = static_cast<uint8_t>(d.planes);
          for (uint32_t p = 0; p < d.planes; ++p) {
            f->fmt.pix_mp.plane_fmt[p].bytesperline = d.stride[p];
            f->fmt.pix_mp.plane_fmt[p].sizeimage = d.sizeimage[p];
          }
        } else {
          f->fmt.pix.pixelformat = d.fourcc;
          f->fmt.pix.width = d.width, f->fmt.pix.height = d.height;
          f->fmt.pix.bytesperline = d.stride[0];
          f->fmt.pix.sizeimage = d.sizeimage[0];
        }
        return 0;
      }
      case VIDIOC_G_PARM:
      case VIDIOC_S_PARM: {
        auto* p = static_cast<v4l2_streamparm*>(arg);
        p->parm.capture.capability = V4L2_CAP_TIMEPERFRAME;
        if (req == VIDIOC_S_PARM) d.fps_denominator = p->parm.capture.timeperframe.denominator;
        return 0;
      }
      case VIDIOC_REQBUFS: {
        auto* r = static_cast<v4l2_requestbuffers*>(arg);
        if (r->count == 0) {
          ++d.reqbufs_zero;
          d.bufs.clear();
          d.queued.clear();
          return 0;
        }
        r->count = r->count > d.cfg.max_buffers ? d.cfg.max_buffers : r->count;
        d.bufs.assign(static_cast<size_t>(r->count) * d.planes, std::vector<uint8_t>());
        for (uint32_t i = 0; i < r->count; ++i)
          for (uint32_t p = 0; p < d.planes; ++p) d.bufs[i * d.planes + p].assign(d.sizeimage[p], 0);
        d.queued.assign(r->count, false);
        return 0;
      }
      case VIDIOC_QUERYBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= d.queued.size()) return fail(EINVAL);
        if (d.cfg.mplane) {
          for (uint32_t p = 0; p < d.planes; ++p) {
            b->m.planes[p].length = d.sizeimage[p];
            b->m.planes[p].m.mem_offset = static_cast<uint32_t>((b->index * d.planes + p) * kOffsetStep);
          }
          b->length = d.planes;
        } else {
          b->length = d.sizeimage[0];
          b->m.offset = static_cast<uint32_t>(b->index * kOffsetStep);
        }
        return 0;
      }
      case VIDIOC_QBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= d.queued.size() || d.queued[b->index]) return fail(EINVAL);
        d.queued[b->index] = true;
        d.queue_order.push_back(b->index);
        return 0;
      }
      case VIDIOC_STREAMON: {
        ++d.streamon;
        d.streaming = true;
        arm(d, d.cfg.period_ns);
        return 0;
      }
      case VIDIOC_STREAMOFF: {
        ++d.streamoff;
        d.streaming = false;
        arm(d, 0);
        for (size_t i = 0; i < d.queued.size(); ++i) d.queued[i] = false;
        d.queue_order.clear();
        return 0;
      }
      case VIDIOC_DQBUF: return dqbuf(d, static_cast<v4l2_buffer*>(arg));
      default: return fail(ENOTTY);
    }
  }

 private:
  static constexpr size_t kOffsetStep = 1u << 20;

  static int fail(int e) {
    errno = e;
    return -1;
  }
  static uint32_t type(const Device& d) {
    return d.cfg.mplane ? V4L2_BUF_TYPE_VIDEO_CAPTURE_MPLANE : V4L2_BUF_TYPE_VIDEO_CAPTURE;
  }
  static void layout(Device* d) {
    const uint32_t w = d->width, h = d->height, pad = d->cfg.stride_pad;
    d->planes = d->fourcc == V4L2_PIX_FMT_NV12M ? 2 : 1;
    switch (d->fourcc) {
      case V4L2_PIX_FMT_NV12:
        d->stride[0] = w + pad;
        d->sizeimage[0] = d->stride[0] * h * 3 / 2;
        break;
      case V4L2_PIX_FMT_NV12M:
        d->stride[0] = d->stride[1] = w + pad;
        d->sizeimage[0] = d->stride[0] * h;
        d->sizeimage[1] = d->stride[1] * h / 2;
        break;
      case V4L2_PIX_FMT_RGB24:
      case V4L2_PIX_FMT_BGR24:
        d->stride[0] = 3 * w + pad;
        d->sizeimage[0] = d->stride[0] * h;
        break;
      default:
        d->stride[0] = 2 * w + pad;
        d->sizeimage[0] = d->stride[0] * h;
    }
  }
  static void arm(Device& d, uint64_t period) {
    itimerspec t;
    std::memset(&t, 0, sizeof t);
    t.it_value.tv_sec = static_cast<time_t>(period / 1000000000ull);
    t.it_value.tv_nsec = static_cast<long>(period % 1000000000ull);
    t.it_interval = t.it_value;
    timerfd_settime(d.fd, 0, &t, nullptr);
  }
  int dqbuf(Device& d, v4l2_buffer* b) {
    ++d.dqbuf_calls;
    if (d.cfg.eintr_every_dqbuf && d.dqbuf_calls % d.cfg.eintr_every_dqbuf == 0) return fail(EINTR);
    if (!d.streaming) return fail(EINVAL);
    if (d.cfg.enodev_after && d.sequence >= static_cast<uint64_t>(d.cfg.enodev_after)) return fail(ENODEV);
    uint64_t expirations = 0;
    if (::read(d.fd, &expirations, sizeof expirations) == sizeof expirations) d.pending += expirations;
    if (d.sequence >= d.cfg.stall_after) {
      arm(d, 0);
      d.pending = 0;
    }
    if (d.pending == 0 || d.queue_order.empty()) return fail(EAGAIN);
    --d.pending;
    const uint32_t index = d.queue_order.front();
    d.queue_order.erase(d.queue_order.begin());
    d.queued[index] = false;
    const uint64_t seq = d.sequence++;
    for (uint32_t p = 0; p < d.planes; ++p) {
      std::vector<uint8_t>& mem = d.bufs[index * d.planes + p];
      const uint32_t rows = static_cast<uint32_t>(mem.size() / d.stride[p]);
      for (uint32_t y = 0; y < rows; ++y)
        for (uint32_t x = 0; x < d.stride[p]; ++x) mem[y * d.stride[p] + x] = static_cast<uint8_t>(x + y + seq);
    }
    const uint64_t nth = seq + 1;
    const bool short_frame = d.cfg.short_every && nth % static_cast<uint64_t>(d.cfg.short_every) == 0;
    const bool error = d.cfg.error_every && nth % static_cast<uint64_t>(d.cfg.error_every) == 0;
    timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    b->index = index;
    b->sequence = static_cast<uint32_t>(seq);
    b->flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | (error ? V4L2_BUF_FLAG_ERROR : 0u);
    b->timestamp.tv_sec = now.tv_sec;
    b->timestamp.tv_usec = now.tv_nsec / 1000;
    for (uint32_t p = 0; p < d.planes; ++p) {
      const uint32_t used = short_frame ? d.sizeimage[p] / 2 : d.sizeimage[p];
      if (d.cfg.mplane) b->m.planes[p].bytesused = used, b->m.planes[p].data_offset = 0;
      else b->bytesused = used;
    }
    return 0;
  }

  std::map<std::string, FakeDeviceConfig> configs_;
  std::map<int, Device> devices_;
  std::map<std::string, int> by_path_;
};

}  // namespace testing
}  // namespace dtrt
