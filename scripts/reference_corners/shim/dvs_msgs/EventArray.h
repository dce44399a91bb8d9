// Stand-in for `dvs_msgs::Event` (fields as in rpg_dvs_ros): x, y, ts, polarity.
#pragma once
#include <cstdint>
#include <vector>
#include <ros/ros.h>

namespace dvs_msgs {
struct Event {
  uint16_t x = 0;
  uint16_t y = 0;
  ros::Time ts;
  uint8_t polarity = 0;
};
struct EventArray {
  std::vector<Event> events;
};
}  // namespace dvs_msgs
