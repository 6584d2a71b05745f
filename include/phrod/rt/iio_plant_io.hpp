#pragma once
/// @file iio_plant_io.hpp
/// phrod-rt's DAQ backend over libiio (--plant iio --iio-config FILE; built when CMake finds
/// libiio, PHROD_WITH_IIO): the four position sensors are IIO input channels (an ADC reading
/// the laser sensors' analogue outputs) and the two amplifier commands IIO output channels (a
/// DAC driving the A400DI's inputs), read and written through their `raw` attributes, in any
/// libiio context: the local kernel drivers ("local:"), a remote iiod ("ip:HOST"), USB, or an
/// XML description ("xml:FILE": the channels exist but cannot be read, which tests the
/// configuration).
///
/// Conversions, per channel (linear, the DAQ's and the sensor's gains folded together):
///   position (m) = (raw - zero_counts) * m_per_count          (sensors)
///   raw = zero_counts + round(command (V) * counts_per_volt)   (amplifier commands)
/// The output codes of the controller's whole command range, voltage_min / amplifier_gain to
/// voltage_max / amplifier_gain, must lie inside [min_counts, max_counts] (checked when the
/// backend is made), so a command is never clamped by the DAC.
///
/// Each successful read is a new conversion (the sysfs `raw` attribute converts on read), its
/// sequence number one more than the last. A read or write that fails ends the run: the tick's
/// end reports the fault naming the signal, its channel and the error (the runner then writes
/// the safe command, 0 V, and stops). Unlike the simulated and the shared-memory backends, each
/// attribute access is a system call (and libiio's local backend opens the attribute file each
/// time): a rate of a few kHz, not the 10 kHz of the shared memory; libiio's buffered (DMA)
/// streaming is not used.
///
/// The configuration file (`key = value` lines, `#` comments; parse_iio_config):
///   context = local:                  # the libiio URI (default local:)
///   tip_x = adc:voltage0              # DEVICE:CHANNEL (the device's name, label or id)
///   tip_x.m_per_count = 6.1e-9        # finite, non-zero; tip_x.zero_counts (default 0)
///   ... tip_y, tube_x, tube_y (inputs), drive_x, drive_y (outputs) ...
///   drive_x.counts_per_volt = 3276.7  # finite, non-zero; drive_x.zero_counts (default 0)
///   drive_x.min_counts = 0            # the DAC's code range (required)
///   drive_x.max_counts = 65535

#include <array>
#include <cstdint>
#include <memory>
#include <string>

#include "phrod/rt/realtime_runner.hpp"

struct iio_context;
struct iio_channel;

namespace phrod::rt {

/// One IIO channel of the map: which signal (tip_x, ...), where, and its conversion.
struct IioChannelSpec {
  std::string device;   ///< The device's name, label or id (iio:device0).
  std::string channel;  ///< The channel's id (voltage0) or name.
  double scale = 0.0;   ///< Sensors: m per count; outputs: counts per V.
  double zero_counts = 0.0;
  double min_counts = 0.0;  ///< Outputs only: the DAC's code range.
  double max_counts = 0.0;
};

/// The six signals in the order of kIioSignalNames.
struct IioConfig {
  std::string context_uri = "local:";
  std::array<IioChannelSpec, 6> signals;
};

/// tip_x, tip_y, tube_x, tube_y (inputs), drive_x, drive_y (outputs).
extern const char* const kIioSignalNames[6];

/// Parses a configuration file's text (`source` names it in the errors). Throws
/// std::invalid_argument naming the file, the line and the key, the value and the valid range
/// (an unknown or repeated key, a missing one, a bad number or DEVICE:CHANNEL).
IioConfig parse_iio_config(const std::string& text, const std::string& source);
/// Reads and parses the file at `path` (a file that cannot be read: std::invalid_argument
/// naming --iio-config).
IioConfig read_iio_config(const std::string& path);

class IioPlantIo final : public RealtimeIo {
 public:
  /// Opens the context and resolves the six channels; checks that the outputs' codes cover
  /// the controller's command range [voltage_min, voltage_max] / amplifier_gain. Throws
  /// std::invalid_argument naming the key, its value and what the context offers (a missing
  /// device lists the context's devices), or the URI when the context cannot be opened.
  IioPlantIo(const IioConfig& config, const EmbeddedControllerConfig& controller);
  ~IioPlantIo() override;
  IioPlantIo(const IioPlantIo&) = delete;
  IioPlantIo& operator=(const IioPlantIo&) = delete;

  void begin_tick(std::int64_t tick) noexcept override;
  PositionSensor& tip_sensor(int axis) noexcept override;
  PositionSensor& tube_sensor(int axis) noexcept override;
  VoltageOutput& output(int axis) noexcept override;
  bool end_tick(std::int64_t tick) noexcept override;
  const char* fault() const noexcept override { return fault_; }
  /// The last command written successfully times the amplifier's gain, V.
  double delivered_voltage(int axis) const noexcept override;

  /// The output code of a command, V (what write sends).
  long long code_of(int axis, double command) const noexcept;

 private:
  struct Sensor;
  struct Output;
  void record_fault(int signal, int error) noexcept;

  IioConfig config_;
  double amplifier_gain_;
  iio_context* context_ = nullptr;
  std::unique_ptr<Sensor> sensors_[4];  ///< tip_x, tip_y, tube_x, tube_y
  std::unique_ptr<Output> outputs_[2];
  char fault_[512] = "";
};

}  // namespace phrod::rt
