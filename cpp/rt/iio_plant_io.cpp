#include "phrod/rt/iio_plant_io.hpp"

#include <iio.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "phrod/core/validation.hpp"

namespace phrod::rt {

const char* const kIioSignalNames[6] = {"tip_x", "tip_y", "tube_x", "tube_y", "drive_x", "drive_y"};

namespace {

constexpr int kSensors = 4;
const char* const kSignalRoles[6] = {
    "the x tip sensor's input channel",         "the y tip sensor's input channel",
    "the x tube sensor's input channel",        "the y tube sensor's input channel",
    "the x amplifier command's output channel", "the y amplifier command's output channel"};

bool is_output(int signal) { return signal >= kSensors; }

std::string trim(const std::string& text) {
  const auto first = text.find_first_not_of(" \t\r");
  if (first == std::string::npos) return "";
  const auto last = text.find_last_not_of(" \t\r");
  return text.substr(first, last - first + 1);
}

// A whole number a DAC code can be (|x| < 2^53).
bool integral(double value) {
  return std::isfinite(value) && std::floor(value) == value && std::fabs(value) < 9.007e15;
}

std::string iio_error_text(int error) {
  char text[256];
  iio_strerror(error < 0 ? -error : error, text, sizeof(text));
  return text;
}

}  // namespace

IioConfig parse_iio_config(const std::string& text, const std::string& source) {
  IioConfig config;
  bool seen_channel[6] = {};
  bool seen_scale[6] = {};
  bool seen_min[6] = {}, seen_max[6] = {};
  std::vector<std::string> keys;
  std::istringstream lines(text);
  std::string line;
  int number = 0;
  while (std::getline(lines, line)) {
    ++number;
    const std::string where = "--iio-config " + source + " line " + std::to_string(number) + ": ";
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    line = trim(line);
    if (line.empty()) continue;
    const auto equals = line.find('=');
    if (equals == std::string::npos) {
      throw std::invalid_argument(where + "'" + line + "' is not a 'key = value' line");
    }
    const std::string key = trim(line.substr(0, equals));
    const std::string value = trim(line.substr(equals + 1));
    for (const std::string& earlier : keys) {
      if (earlier == key) throw std::invalid_argument(where + key + " is given twice");
    }
    keys.push_back(key);
    if (key == "context") {
      if (value.empty())
        throw std::invalid_argument(where + "context = '' is invalid: give a "
                                            "libiio URI (local:, ip:HOST, xml:FILE)");
      config.context_uri = value;
      continue;
    }
    const auto dot = key.find('.');
    const std::string signal_name = key.substr(0, dot);
    int signal = -1;
    for (int s = 0; s < 6; ++s) {
      if (signal_name == kIioSignalNames[s]) signal = s;
    }
    const std::string field = dot == std::string::npos ? "" : key.substr(dot + 1);
    const std::string scale_field = is_output(signal) ? "counts_per_volt" : "m_per_count";
    const bool known =
        signal >= 0 && (field.empty() || field == scale_field || field == "zero_counts" ||
                        (is_output(signal) && (field == "min_counts" || field == "max_counts")));
    if (!known) {
      throw std::invalid_argument(
          where + "unknown key '" + key +
          "' (keys: context; tip_x, tip_y, tube_x, tube_y with .m_per_count and .zero_counts; "
          "drive_x, drive_y with .counts_per_volt, .zero_counts, .min_counts and .max_counts)");
    }
    IioChannelSpec& spec = config.signals[signal];
    if (field.empty()) {
      const auto colon = value.rfind(':');
      if (colon == std::string::npos || colon == 0 || colon + 1 == value.size()) {
        throw std::invalid_argument(where + key + " = '" + value +
                                    "' is invalid: it must be DEVICE:CHANNEL (e.g. adc:voltage0)");
      }
      spec.device = value.substr(0, colon);
      spec.channel = value.substr(colon + 1);
      seen_channel[signal] = true;
      continue;
    }
    char* end = nullptr;
    const double parsed = std::strtod(value.c_str(), &end);
    if (value.empty() || end == value.c_str() || *end != '\0') {
      throw std::invalid_argument(where + key + " = '" + value + "' is not a number");
    }
    const std::string bad = where + key + " = " + format_value(parsed) + " is invalid: ";
    if (field == scale_field) {
      if (!(std::isfinite(parsed) && parsed != 0.0)) {
        throw std::invalid_argument(bad + "it must be finite and non-zero (" +
                                    (is_output(signal) ? "counts per V)" : "m per count)"));
      }
      spec.scale = parsed;
      seen_scale[signal] = true;
    } else if (is_output(signal) ? !integral(parsed) : !std::isfinite(parsed)) {
      throw std::invalid_argument(bad + (is_output(signal) ? "it must be a whole number of counts"
                                                           : "it must be finite (counts)"));
    } else if (field == "zero_counts") {
      spec.zero_counts = parsed;
    } else if (field == "min_counts") {
      spec.min_counts = parsed;
      seen_min[signal] = true;
    } else {
      spec.max_counts = parsed;
      seen_max[signal] = true;
    }
  }
  for (int s = 0; s < 6; ++s) {
    const std::string name = kIioSignalNames[s];
    const std::string missing = "--iio-config " + source + ": ";
    if (!seen_channel[s]) {
      throw std::invalid_argument(missing + name + " is missing (DEVICE:CHANNEL of " +
                                  kSignalRoles[s] + ")");
    }
    if (!seen_scale[s]) {
      throw std::invalid_argument(missing + name +
                                  (is_output(s) ? ".counts_per_volt" : ".m_per_count") +
                                  " is missing (its conversion)");
    }
    if (is_output(s)) {
      if (!seen_min[s] || !seen_max[s]) {
        throw std::invalid_argument(missing + name + (seen_min[s] ? ".max_counts" : ".min_counts") +
                                    " is missing (the DAC's code range)");
      }
      const IioChannelSpec& spec = config.signals[s];
      if (!(spec.min_counts < spec.max_counts)) {
        throw std::invalid_argument(
            missing + name + ".max_counts = " + format_value(spec.max_counts) +
            " is invalid: it must be > " + name + ".min_counts = " + format_value(spec.min_counts));
      }
    }
  }
  return config;
}

IioConfig read_iio_config(const std::string& path) {
  std::ifstream file(path);
  if (!file) {
    throw std::invalid_argument("--iio-config = '" + path +
                                "' is invalid: the file cannot be read");
  }
  std::stringstream text;
  text << file.rdbuf();
  return parse_iio_config(text.str(), path);
}

// One sensor: the channel, its conversion and the tick's reading (taken in begin_tick).
struct IioPlantIo::Sensor final : PositionSensor {
  iio_channel* channel = nullptr;
  double m_per_count = 0.0;
  double zero_counts = 0.0;
  SensorReading reading;
  SensorReading read() override { return reading; }
};

struct IioPlantIo::Output final : VoltageOutput {
  IioPlantIo* owner = nullptr;
  int axis = 0;
  iio_channel* channel = nullptr;
  double delivered_command = 0.0;
  void write(double command) override {
    if (!std::isfinite(command)) {  // never from the controller (its drive stage latches one)
      owner->record_fault(kSensors + axis, -EINVAL);
      command = 0.0;
    }
    const long long code = owner->code_of(axis, command);
    const int written = iio_channel_attr_write_longlong(channel, "raw", code);
    if (written < 0) {
      owner->record_fault(kSensors + axis, written);
    } else {
      delivered_command = command;
    }
  }
};

IioPlantIo::IioPlantIo(const IioConfig& config, const EmbeddedControllerConfig& controller)
    : config_(config), amplifier_gain_(controller.amplifier_gain) {
  errno = 0;
  context_ = iio_create_context_from_uri(config.context_uri.c_str());
  if (!context_) {
    const int error = errno ? errno : ENODEV;
    throw std::invalid_argument(
        "context = '" + config.context_uri + "' is invalid: libiio cannot open it (" +
        iio_error_text(error) +
        (config.context_uri == "local:" ? "; no IIO device on this machine: /sys/bus/iio" : "") +
        ")");
  }
  try {
    for (int s = 0; s < 6; ++s) {
      const IioChannelSpec& spec = config.signals[s];
      const std::string key = std::string(kIioSignalNames[s]) + " = '" + spec.device + ":" +
                              spec.channel + "' is invalid: ";
      iio_device* device = iio_context_find_device(context_, spec.device.c_str());
      if (!device) {
        std::string names;
        for (unsigned d = 0; d < iio_context_get_devices_count(context_); ++d) {
          const iio_device* other = iio_context_get_device(context_, d);
          const char* name = iio_device_get_name(other);
          if (!names.empty()) names += ", ";
          names += name ? name : iio_device_get_id(other);
        }
        throw std::invalid_argument(key + "the context '" + config.context_uri +
                                    "' has no device '" + spec.device +
                                    "' (its devices: " + (names.empty() ? "none" : names) + ")");
      }
      const bool output = is_output(s);
      iio_channel* channel = iio_device_find_channel(device, spec.channel.c_str(), output);
      if (!channel) {
        const bool other_way = iio_device_find_channel(device, spec.channel.c_str(), !output);
        throw std::invalid_argument(
            key + "device '" + spec.device + "' has no " + (output ? "output" : "input") +
            " channel '" + spec.channel + "'" +
            (other_way ? std::string(" (it is an ") + (output ? "input" : "output") + " channel; " +
                             kIioSignalNames[s] + " is " + kSignalRoles[s] + ")"
                       : ""));
      }
      if (!iio_channel_find_attr(channel, "raw")) {
        throw std::invalid_argument(key + "its channel has no 'raw' attribute");
      }
      if (output) {
        auto out = std::make_unique<Output>();
        out->owner = this;
        out->axis = s - kSensors;
        out->channel = channel;
        outputs_[s - kSensors] = std::move(out);
      } else {
        auto sensor = std::make_unique<Sensor>();
        sensor->channel = channel;
        sensor->m_per_count = spec.scale;
        sensor->zero_counts = spec.zero_counts;
        sensors_[s] = std::move(sensor);
      }
    }
    // The DAC must reach every command the controller can send: its clamped voltages over the
    // amplifier's gain.
    for (int a = 0; a < 2; ++a) {
      const IioChannelSpec& spec = config.signals[kSensors + a];
      const double commands[2] = {controller.voltage_min / amplifier_gain_,
                                  controller.voltage_max / amplifier_gain_};
      for (const double command : commands) {
        const double code = spec.zero_counts + std::round(command * spec.scale);
        if (!(code >= spec.min_counts && code <= spec.max_counts)) {
          throw std::invalid_argument(
              std::string(kIioSignalNames[kSensors + a]) +
              ".counts_per_volt = " + format_value(spec.scale) +
              " is invalid: the controller's command " + format_value(command) +
              " V (its voltage limit " + format_value(command * amplifier_gain_) +
              " V over the amplifier's gain " + format_value(amplifier_gain_) + ") is code " +
              format_value(code) + ", outside the DAC's range " + format_value(spec.min_counts) +
              ".." + format_value(spec.max_counts));
        }
      }
    }
  } catch (...) {
    iio_context_destroy(context_);
    throw;
  }
}

IioPlantIo::~IioPlantIo() {
  if (context_) iio_context_destroy(context_);
}

long long IioPlantIo::code_of(int axis, double command) const noexcept {
  const IioChannelSpec& spec = config_.signals[kSensors + axis];
  return static_cast<long long>(spec.zero_counts + std::round(command * spec.scale));
}

void IioPlantIo::record_fault(int signal, int error) noexcept {
  if (fault_[0] != '\0') return;  // the first fault is the cause
  const IioChannelSpec& spec = config_.signals[signal];
  char text[256];
  iio_strerror(error < 0 ? -error : error, text, sizeof(text));
  std::snprintf(fault_, sizeof(fault_), "iio: %s %s (%s:%s) failed: %s",
                is_output(signal) ? "writing" : "reading", kIioSignalNames[signal],
                spec.device.c_str(), spec.channel.c_str(), text);
}

void IioPlantIo::begin_tick(std::int64_t) noexcept {
  for (int s = 0; s < kSensors; ++s) {
    Sensor& sensor = *sensors_[s];
    long long raw = 0;
    const int error = iio_channel_attr_read_longlong(sensor.channel, "raw", &raw);
    if (error < 0) {
      sensor.reading.valid = false;
      record_fault(s, error);
      continue;
    }
    sensor.reading.position = (static_cast<double>(raw) - sensor.zero_counts) * sensor.m_per_count;
    sensor.reading.valid = true;
    ++sensor.reading.sequence;
  }
}

// Signals 0..3 are tip_x, tip_y, tube_x, tube_y.
PositionSensor& IioPlantIo::tip_sensor(int axis) noexcept { return *sensors_[axis]; }
PositionSensor& IioPlantIo::tube_sensor(int axis) noexcept { return *sensors_[2 + axis]; }
VoltageOutput& IioPlantIo::output(int axis) noexcept { return *outputs_[axis]; }

bool IioPlantIo::end_tick(std::int64_t) noexcept { return fault_[0] == '\0'; }

double IioPlantIo::delivered_voltage(int axis) const noexcept {
  return outputs_[axis]->delivered_command * amplifier_gain_;
}

}  // namespace phrod::rt
