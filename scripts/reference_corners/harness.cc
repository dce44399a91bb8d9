// Runs the public C++ reference corner detectors (FA-Harris: github ruoxianglee/FA-Harris,
// `include/fa_harris/src/fa_harris_detector.cc`; Arc*: github ialzugaray/arc_star_ros,
// `arc_star/src/arc_star_detector.cc`) over a binary event file and writes one flag per event.
// Built by scripts/check_corners_against_reference.py, which patches the sensor size (and,
// where asked, the time unit and the sort) in a copy of the reference sources; see there.
//
// Input: little-endian records {int64 t_us; uint16 x; uint16 y; uint8 p; 3 bytes pad}.
// Usage: harness fa_harris|arc_star EVENTS FLAGS_OUT [REPEATS] [--micros] [--print-kernels]
// Prints "ns_per_event_median <v>" (detector loop only, fresh detector per repeat) and
// "corners <n>". Times are thread CPU time (CLOCK_THREAD_CPUTIME_ID).
#include <algorithm>
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include <time.h>

#include "acd/arc_star_detector.h"
#include "fa_harris_detector.h"

// Thread CPU time: the machine is shared, and wall time counts other processes' slices.
static double cpu_ns() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return double(ts.tv_sec) * 1e9 + double(ts.tv_nsec);
}

struct Rec {
  int64_t t;
  uint16_t x, y;
  uint8_t p, pad[3];
};
static_assert(sizeof(Rec) == 16, "record layout");

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s fa_harris|arc_star EVENTS FLAGS [REPEATS] [--micros] [--print-kernels]\n", argv[0]);
    return 2;
  }
  const std::string which = argv[1];
  int repeats = 1;
  bool micros = false, kernels = false;
  for (int i = 4; i < argc; i++) {
    if (!std::strcmp(argv[i], "--micros")) micros = true;
    else if (!std::strcmp(argv[i], "--print-kernels")) kernels = true;
    else repeats = std::max(1, std::atoi(argv[i]));
  }
  std::ifstream in(argv[2], std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t n = bytes.size() / sizeof(Rec);
  std::vector<Rec> recs(n);
  std::memcpy(recs.data(), bytes.data(), n * sizeof(Rec));

  // Events in the form each reference takes them: seconds as double (ROS `toSec()`, the
  // app's `file >> t`), or microseconds as double with the threshold patched to 50000.
  std::vector<dvs_msgs::Event> fa(n);
  std::vector<double> ts(n);
  for (size_t i = 0; i < n; i++) {
    ts[i] = micros ? double(recs[i].t) : double(recs[i].t) / 1e6;
    fa[i].x = recs[i].x;
    fa[i].y = recs[i].y;
    fa[i].ts.sec = ts[i];
    fa[i].polarity = recs[i].p;
  }

  if (kernels) {
    auto d = std::make_unique<fa_harris::FAHarrisDetector>();
    for (int x = 0; x < 5; x++)
      for (int y = 0; y < 5; y++) {
        uint64_t b;
        double v = d->h_(x, y);
        std::memcpy(&b, &v, 8);
        std::printf("h %d %d %016" PRIx64 "\n", x, y, b);
      }
  }

  std::vector<uint8_t> flags(n, 0);
  std::vector<double> ns;
  size_t corners = 0;
  for (int r = 0; r < repeats; r++) {
    std::fill(flags.begin(), flags.end(), 0);
    corners = 0;
    if (which == "fa_harris") {
      auto d = std::make_unique<fa_harris::FAHarrisDetector>();
      const double t0 = cpu_ns();
      for (size_t i = 0; i < n; i++) {
        if (d->isCorner(fa[i])) {
          flags[i] = 1;
          corners++;
        }
      }
      const double t1 = cpu_ns();
      ns.push_back((t1 - t0) / double(n));
    } else {
      auto d = std::make_unique<acd::ArcStarDetector>();
      const double t0 = cpu_ns();
      for (size_t i = 0; i < n; i++) {
        if (d->isCorner(ts[i], recs[i].x, recs[i].y, recs[i].p != 0)) {
          flags[i] = 1;
          corners++;
        }
      }
      const double t1 = cpu_ns();
      ns.push_back((t1 - t0) / double(n));
    }
  }
  std::sort(ns.begin(), ns.end());
  std::ofstream out(argv[3], std::ios::binary);
  out.write(reinterpret_cast<const char*>(flags.data()), flags.size());
  std::printf("events %zu\ncorners %zu\nns_per_event_median %.3f\n", n, corners, ns[ns.size() / 2]);
  return 0;
}
