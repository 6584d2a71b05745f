#pragma once
/// @file hardware_shim.hpp
/// The interfaces between the embedded controller and a rig (thesis §6.3: two laser sensors
/// through ADCs, a DAC into a 20x amplifier, a fixed-rate loop on a dSpace board), a fixed-rate
/// control loop over them, and a crash-tolerant sample log.
///
/// Real hardware implements PositionSensor, VoltageOutput and Clock; the simulated rig
/// (simulated_rig.hpp) implements the same three, so the loop and the controller run unchanged.

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "phrod/control/embedded_controller.hpp"

namespace phrod {

/// One conversion of a position sensor.
struct SensorReading {
  double position = 0.0;       ///< m.
  std::uint32_t sequence = 0;  ///< Advances with every new conversion.
  bool valid = true;  ///< False when the sensor reports an error (out of range, no target).
};

class PositionSensor {
 public:
  virtual ~PositionSensor() = default;
  /// The latest conversion. Must not block longer than a fraction of the sample period.
  virtual SensorReading read() = 0;
};

class VoltageOutput {
 public:
  virtual ~VoltageOutput() = default;
  /// Writes the amplifier's input command, V (the DAC output).
  virtual void write(double command) = 0;
};

class Clock {
 public:
  virtual ~Clock() = default;
  virtual double now() = 0;                   ///< s, monotonic.
  virtual void sleep_until(double time) = 0;  ///< Returns at or after `time`.
};

/// Wall-clock time from std::chrono::steady_clock.
class SteadyClock final : public Clock {
 public:
  SteadyClock();
  double now() override;
  void sleep_until(double time) override;

 private:
  double origin_;
};

/// One logged control period.
struct LogRecord {
  double time;           ///< s since the loop started.
  double tip;            ///< measured tip position, m.
  double actuator;       ///< measured tube position, m.
  double target;         ///< p*, m.
  double voltage;        ///< tube voltage, V.
  double command;        ///< amplifier input, V.
  double lateness;       ///< how late the tick started, s.
  std::uint32_t status;  ///< EmbeddedStatus bits.
};

/// Append-only log of every period: a CSV text file written through a stdio buffer and flushed
/// every `flush_every` records, so a crash loses at most the last unflushed records and leaves
/// a file whose complete lines are valid. `read` skips an incomplete last line.
class SampleLog {
 public:
  static constexpr const char* kHeader =
      "t_s,tip_m,actuator_m,target_m,voltage_V,command_V,lateness_s,status";

  /// Opens (truncates) `path` and writes the header. Throws std::runtime_error on failure.
  SampleLog(const std::string& path, int flush_every = 1000);
  ~SampleLog();
  SampleLog(const SampleLog&) = delete;
  SampleLog& operator=(const SampleLog&) = delete;

  /// Formats into a fixed buffer; no heap allocation.
  void append(const LogRecord& record);
  void flush();
  long records() const { return records_; }

  /// Reads every complete record of a log; throws std::runtime_error if the header is wrong.
  static std::vector<LogRecord> read(const std::string& path);

 private:
  std::FILE* file_ = nullptr;
  int flush_every_;
  long records_ = 0;
};

/// Timing statistics of a run.
struct LoopStatistics {
  long ticks = 0;
  long overruns = 0;               ///< Periods whose work ended after the next tick was due.
  double max_lateness = 0.0;       ///< s: worst start delay of a tick (jitter).
  double mean_lateness = 0.0;      ///< s.
  std::uint32_t status_union = 0;  ///< OR of every step's status bits.
};

/// Desired position p*(t) for one axis.
class TargetSchedule {
 public:
  virtual ~TargetSchedule() = default;
  virtual double target(double time) const = 0;
};

/// Runs the controller at its sample period over the interfaces: read both sensors, step,
/// write the command, log, wait for the next tick. A sensor reading marked invalid counts as a
/// non-finite sample (the controller's fault path). No allocation inside the loop.
class ControlLoop {
 public:
  ControlLoop(EmbeddedController& controller, PositionSensor& tip, PositionSensor& actuator,
              VoltageOutput& output, Clock& clock);

  /// Runs for `duration` s (validated: finite, > 0). `log` may be null. `stop` is polled every
  /// tick, so another thread (or a signal handler) can end the run cleanly; the output is set to
  /// the controller's safe voltage when the run ends.
  LoopStatistics run(double duration, const TargetSchedule& schedule, SampleLog* log,
                     const volatile bool* stop = nullptr);

 private:
  EmbeddedController& controller_;
  PositionSensor& tip_;
  PositionSensor& actuator_;
  VoltageOutput& output_;
  Clock& clock_;
};

}  // namespace phrod
