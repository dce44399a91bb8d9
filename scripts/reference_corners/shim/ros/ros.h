// Stand-in for the one piece of ROS the FA-Harris detector uses: `ros::Time::toSec()`.
// Lets `fa_harris_detector.cc` compile unmodified without ROS (harness only).
#pragma once
#include <cstdint>

namespace ros {
struct Time {
  double sec = 0.0;
  double toSec() const { return sec; }
};
}  // namespace ros
