// phrod-rt's libiio backend (include/phrod/rt/iio_plant_io.hpp, issue 19): the configuration
// file's refusals (the line, the key, the value and the range); the channels resolved in an XML
// context (a missing device lists the context's, a channel of the wrong direction says so, the
// DAC's range checked against the controller's commands) and the runner going safe on the first
// read an XML context cannot serve; and a loopback through libiio's local backend on a sysfs
// tree made in a private mount namespace (root only; skipped otherwise): the codes read convert
// to positions, commands to codes, the runner closes the loop over a plant thread writing the
// ADC's files, ends with the safe code, and a vanished channel ends a run safely.
#include <gtest/gtest.h>
#include <sched.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

#include "phrod/rt/iio_plant_io.hpp"
#include "phrod/rt/monotonic_clock.hpp"
#include "phrod/rt/realtime_runner.hpp"

namespace phrod::rt {
namespace {

std::string temp_path(const std::string& name) {
  return ::testing::TempDir() + "phrod_rt_iio_" + std::to_string(getpid()) + "_" + name;
}

template <typename Function>
std::string refusal(Function function) {
  try {
    function();
  } catch (const std::invalid_argument& error) {
    return error.what();
  }
  return "(no exception)";
}

// A rig's map: a 4-channel ADC at 1 nm per count (signed codes), a 2-channel 16-bit DAC at
// 3276.7 counts per V around mid-scale (±10 V: the A400DI's ±200 V over its gain of 20).
std::string rig_config(const std::string& context) {
  return "context = " + context +
         "\n"
         "# the laser sensors' outputs on the ADC\n"
         "tip_x = adc:voltage0\n"
         "tip_y = adc:voltage1\n"
         "tube_x = adc:voltage2\n"
         "tube_y = adc:voltage3   # the y tube sensor\n"
         "tip_x.m_per_count = 1e-9\n"
         "tip_y.m_per_count = 1e-9\n"
         "tube_x.m_per_count = 1e-9\n"
         "tube_y.m_per_count = 1e-9\n"
         "tube_y.zero_counts = 5\n"
         "drive_x = dac:voltage0\n"
         "drive_y = dac:voltage1\n"
         "drive_x.counts_per_volt = 3276.7\n"
         "drive_y.counts_per_volt = 3276.7\n"
         "drive_x.zero_counts = 32768\n"
         "drive_y.zero_counts = 32768\n"
         "drive_x.min_counts = 0\n"
         "drive_y.min_counts = 0\n"
         "drive_x.max_counts = 65535\n"
         "drive_y.max_counts = 65535\n";
}

// `text` with the line starting with `key` replaced by `line` (removed when empty).
std::string with_line(const std::string& text, const std::string& key, const std::string& line) {
  std::istringstream in(text);
  std::string out, current;
  while (std::getline(in, current)) {
    if (current.rfind(key + " ", 0) == 0) {
      if (!line.empty()) out += line + "\n";
    } else {
      out += current + "\n";
    }
  }
  return out;
}

TEST(RtIioConfig, ParsesTheMapAndRefusesBadLinesNamingThem) {
  const IioConfig config = parse_iio_config(rig_config("local:"), "rig.conf");
  EXPECT_EQ(config.context_uri, "local:");
  EXPECT_EQ(config.signals[3].device, "adc");
  EXPECT_EQ(config.signals[3].channel, "voltage3");
  EXPECT_EQ(config.signals[3].zero_counts, 5.0);
  EXPECT_EQ(config.signals[4].scale, 3276.7);
  EXPECT_EQ(config.signals[5].max_counts, 65535.0);
  // A device id with a colon: split at the last one.
  EXPECT_EQ(parse_iio_config(with_line(rig_config("local:"), "tip_x", "tip_x = iio:device0:v0"),
                             "r")
                .signals[0]
                .device,
            "iio:device0");

  const std::string text = rig_config("local:");
  const auto refused = [&](const std::string& key, const std::string& line) {
    return refusal([&] { parse_iio_config(with_line(text, key, line), "rig.conf"); });
  };
  EXPECT_EQ(refused("tip_x.m_per_count", "tip_x.m_per_count = 0"),
            "--iio-config rig.conf line 7: tip_x.m_per_count = 0 is invalid: it must be finite "
            "and non-zero (m per count)");
  EXPECT_EQ(refused("tip_x.m_per_count", "tip_x.m_per_count = abc"),
            "--iio-config rig.conf line 7: tip_x.m_per_count = 'abc' is not a number");
  EXPECT_EQ(refused("drive_x.counts_per_volt", "drive_x.counts_per_volt = inf"),
            "--iio-config rig.conf line 14: drive_x.counts_per_volt = inf is invalid: it must be "
            "finite and non-zero (counts per V)");
  EXPECT_EQ(refused("drive_x.zero_counts", "drive_x.zero_counts = 0.5"),
            "--iio-config rig.conf line 16: drive_x.zero_counts = 0.5 is invalid: it must be a "
            "whole number of counts");
  EXPECT_EQ(refused("drive_y.max_counts", "drive_y.max_counts = -1"),
            "--iio-config rig.conf: drive_y.max_counts = -1 is invalid: it must be > "
            "drive_y.min_counts = 0");
  EXPECT_EQ(refused("tip_y", "tip_y = adc"),
            "--iio-config rig.conf line 4: tip_y = 'adc' is invalid: it must be DEVICE:CHANNEL "
            "(e.g. adc:voltage0)");
  EXPECT_EQ(refused("drive_y", ""),
            "--iio-config rig.conf: drive_y is missing (DEVICE:CHANNEL of the y amplifier "
            "command's output channel)");
  EXPECT_EQ(refused("tube_x.m_per_count", ""),
            "--iio-config rig.conf: tube_x.m_per_count is missing (its conversion)");
  EXPECT_EQ(refused("drive_x.min_counts", ""),
            "--iio-config rig.conf: drive_x.min_counts is missing (the DAC's code range)");
  EXPECT_NE(refused("tip_x", "tip_x.min_counts = 3").find("unknown key 'tip_x.min_counts'"),
            std::string::npos);
  EXPECT_NE(refused("tip_x", "gain = 3").find("line 3: unknown key 'gain'"), std::string::npos);
  EXPECT_EQ(refused("tip_x", "tip_x"),
            "--iio-config rig.conf line 3: 'tip_x' is not a 'key = value' line");
  EXPECT_EQ(refusal([&] { parse_iio_config(text + "tip_x = adc:voltage9\n", "rig.conf"); }),
            "--iio-config rig.conf line 22: tip_x is given twice");
  EXPECT_EQ(refusal([] { read_iio_config("/nonexistent/rig.conf"); }),
            "--iio-config = '/nonexistent/rig.conf' is invalid: the file cannot be read");
}

// An XML description of the rig's two devices (libiio's DTD inline, as iio_info -x writes it).
std::string write_xml_context() {
  const std::string path = temp_path("context.xml");
  std::ofstream file(path);
  file
      << "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n"
         "<!DOCTYPE context [<!ELEMENT context (device)*><!ELEMENT device "
         "(channel|attribute)*><!ELEMENT channel (scan-element?,attribute*)><!ELEMENT attribute "
         "EMPTY><!ELEMENT scan-element EMPTY><!ATTLIST context name CDATA #REQUIRED description "
         "CDATA #IMPLIED><!ATTLIST device id CDATA #REQUIRED name CDATA #IMPLIED><!ATTLIST "
         "channel id CDATA #REQUIRED type (input|output) #REQUIRED name CDATA #IMPLIED><!ATTLIST "
         "scan-element index CDATA #REQUIRED format CDATA #REQUIRED scale CDATA #IMPLIED><!ATTLIST "
         "attribute name CDATA #REQUIRED filename CDATA #IMPLIED value CDATA #IMPLIED>]>\n"
         "<context name=\"xml\">\n<device id=\"iio:device0\" name=\"adc\">\n";
  for (int c = 0; c < 4; ++c) {
    file << "<channel id=\"voltage" << c << "\" type=\"input\"><attribute name=\"raw\" "
         << "filename=\"in_voltage" << c << "_raw\"/></channel>\n";
  }
  file << "<channel id=\"temp\" type=\"input\"><attribute name=\"input\" "
          "filename=\"in_temp_input\"/></channel>\n"
          "</device>\n<device id=\"iio:device1\" name=\"dac\">\n";
  for (int c = 0; c < 2; ++c) {
    file << "<channel id=\"voltage" << c << "\" type=\"output\"><attribute name=\"raw\" "
         << "filename=\"out_voltage" << c << "_raw\"/></channel>\n";
  }
  file << "</device>\n</context>\n";
  return path;
}

TEST(RtIioPlantIo, ResolvesTheChannelsOfAnXmlContextAndRefusesWhatItLacks) {
  const std::string xml = write_xml_context();
  const std::string uri = "xml:" + xml;
  const std::string text = rig_config(uri);
  const EmbeddedControllerConfig controller;
  { IioPlantIo io(parse_iio_config(text, "rig.conf"), controller); }  // resolves: no throw
  const auto refused = [&](const std::string& key, const std::string& line) {
    return refusal(
        [&] { IioPlantIo io(parse_iio_config(with_line(text, key, line), "r"), controller); });
  };
  EXPECT_EQ(refused("tip_x", "tip_x = scope:voltage0"),
            "tip_x = 'scope:voltage0' is invalid: the context '" + uri +
                "' has no device 'scope' (its devices: adc, dac)");
  EXPECT_EQ(refused("tube_x", "tube_x = adc:voltage7"),
            "tube_x = 'adc:voltage7' is invalid: device 'adc' has no input channel 'voltage7'");
  EXPECT_EQ(refused("drive_y", "drive_y = adc:voltage1"),
            "drive_y = 'adc:voltage1' is invalid: device 'adc' has no output channel 'voltage1' "
            "(it is an input channel; drive_y is the y amplifier command's output channel)");
  EXPECT_EQ(refused("tip_y", "tip_y = dac:voltage0"),
            "tip_y = 'dac:voltage0' is invalid: device 'dac' has no input channel 'voltage0' (it "
            "is an output channel; tip_y is the y tip sensor's input channel)");
  EXPECT_EQ(refused("tip_y", "tip_y = adc:temp"),
            "tip_y = 'adc:temp' is invalid: its channel has no 'raw' attribute");
  // 2000 counts per V: the ±10 V commands are codes 32768 ± 20000, inside 0..65535; 4000 counts
  // per V would need 72768.
  EXPECT_EQ(refused("drive_x.counts_per_volt", "drive_x.counts_per_volt = 4000"),
            "drive_x.counts_per_volt = 4000 is invalid: the controller's command -10 V (its "
            "voltage limit -200 V over the amplifier's gain 20) is code -7232, outside the DAC's "
            "range 0..65535");
  EXPECT_NE(refusal([&] {
              IioPlantIo io(parse_iio_config(rig_config("xml:/nonexistent.xml"), "r"), controller);
            }).find("context = 'xml:/nonexistent.xml' is invalid: libiio cannot open it ("),
            std::string::npos);
  std::remove(xml.c_str());
}

// An XML context describes channels but cannot convert: the runner's first tick fails its read,
// names the signal, its channel and the error, and goes safe.
TEST(RtIioPlantIo, AContextThatCannotReadEndsTheRunSafely) {
  const std::string xml = write_xml_context();
  RunnerOptions options;
  options.controller.sample_period = 5e-4;
  options.controller.Kt = 1.0;
  options.controller.bt = 0.1;
  options.duration = 1.0;
  IioPlantIo io(parse_iio_config(rig_config("xml:" + xml), "rig.conf"), options.controller);
  MonotonicClock clock;
  const RunnerResult result = run_realtime(io, options, clock, nullptr, nullptr);
  EXPECT_EQ(result.ticks, 1);
  EXPECT_EQ(result.fault,
            "iio: reading tip_x (adc:voltage0) failed: Function not implemented (38)");
  EXPECT_NE(result.status_union[0] & kFaultNonFiniteSample, 0u);  // the invalid sample: 0 V
  std::remove(xml.c_str());
}

// ---- The loopback through libiio's local backend --------------------------------------------
// The local backend reads /sys/bus/iio/devices/*/; in a mount namespace of its own (a forked
// child: unshare(CLONE_NEWNS), every mount made private so nothing propagates back, a tmpfs on
// /sys/bus) the test writes that tree itself: each attribute a regular file the backend opens,
// reads and writes as it would sysfs's.

const char* const kDevices = "/sys/bus/iio/devices";

void write_file(const std::string& path, const std::string& text) {
  // Whole or not at all for a concurrent reader: a temporary file renamed over the old one.
  const std::string temporary = path + ".new";
  {
    std::ofstream file(temporary);
    file << text << "\n";
  }
  std::rename(temporary.c_str(), path.c_str());
}

std::string read_file(const std::string& path) {
  std::ifstream file(path);
  std::string text;
  std::getline(file, text);
  return text.substr(0, text.find('\0'));  // libiio writes the code's terminating NUL too
}

std::string adc(int channel) {
  return std::string(kDevices) + "/iio:device0/in_voltage" + std::to_string(channel) + "_raw";
}
std::string dac(int channel) {
  return std::string(kDevices) + "/iio:device1/out_voltage" + std::to_string(channel) + "_raw";
}

// 0: the private /sys/bus with the ADC (codes 0) and the DAC (mid-scale) is there; else errno.
int make_private_sysfs() {
  if (unshare(CLONE_NEWNS) != 0) return errno;
  if (mount(nullptr, "/", nullptr, MS_REC | MS_PRIVATE, nullptr) != 0) return errno;
  if (mount("phrod-test", "/sys/bus", "tmpfs", 0, nullptr) != 0) return errno;
  mkdir("/sys/bus/iio", 0755);
  mkdir(kDevices, 0755);
  mkdir((std::string(kDevices) + "/iio:device0").c_str(), 0755);
  mkdir((std::string(kDevices) + "/iio:device1").c_str(), 0755);
  write_file(std::string(kDevices) + "/iio:device0/name", "adc");
  write_file(std::string(kDevices) + "/iio:device1/name", "dac");
  for (int c = 0; c < 4; ++c) write_file(adc(c), "0");
  for (int c = 0; c < 2; ++c) write_file(dac(c), "32768");
  return 0;
}

// Runs `body` in a forked child inside the private sysfs; its exit code is the number of
// failed checks (each printed on stderr), 77 when the namespace cannot be made (not root).
template <typename Body>
int in_private_sysfs(Body body) {
  std::fflush(stdout);
  std::fflush(stderr);
  const pid_t child = fork();
  if (child == 0) {
    const int error = make_private_sysfs();
    if (error != 0) {
      std::fprintf(stderr, "no private sysfs: %s\n", std::strerror(error));
      _exit(77);
    }
    int failures = 0;
    try {
      failures = body();
    } catch (const std::exception& exception) {
      std::fprintf(stderr, "exception: %s\n", exception.what());
      failures = 100;
    }
    _exit(failures > 76 ? 76 : failures);
  }
  int status = 0;
  waitpid(child, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 200;
}

#define CHILD_EXPECT(condition, ...)                                       \
  do {                                                                     \
    if (!(condition)) {                                                    \
      std::fprintf(stderr, "%s:%d: %s: ", __FILE__, __LINE__, #condition); \
      std::fprintf(stderr, __VA_ARGS__);                                   \
      std::fprintf(stderr, "\n");                                          \
      ++failures;                                                          \
    }                                                                      \
  } while (0)

TEST(RtIioPlantIo, LoopbackThroughTheLocalBackendConvertsBothWays) {
  const int result = in_private_sysfs([] {
    int failures = 0;
    EmbeddedControllerConfig controller;
    IioPlantIo io(parse_iio_config(rig_config("local:"), "rig.conf"), controller);
    write_file(adc(0), "4000");   // tip x: 4 µm at 1 nm per count
    write_file(adc(1), "-1234");  // tip y
    write_file(adc(2), "3999");   // tube x
    write_file(adc(3), "1005");   // tube y, zero 5 counts: 1 µm
    io.begin_tick(0);
    const SensorReading tip_x = io.tip_sensor(0).read();
    CHILD_EXPECT(tip_x.valid && tip_x.position == 4000 * 1e-9, "tip x %.17g", tip_x.position);
    CHILD_EXPECT(io.tip_sensor(1).read().position == -1234 * 1e-9, "tip y");
    CHILD_EXPECT(io.tube_sensor(0).read().position == 3999 * 1e-9, "tube x");
    CHILD_EXPECT(io.tube_sensor(1).read().position == 1000 * 1e-9, "tube y %.17g",
                 io.tube_sensor(1).read().position);
    io.begin_tick(1);  // each read a new conversion
    CHILD_EXPECT(io.tip_sensor(0).read().sequence == tip_x.sequence + 1, "sequence");
    // 2.5 V: 32768 + round(2.5 x 3276.7) = 32768 + 8192 (8191.75 rounded).
    io.output(0).write(2.5);
    io.output(1).write(-10.0);  // the bottom of the range: 32768 - 32767
    CHILD_EXPECT(read_file(dac(0)) == "40960", "dac x '%s'", read_file(dac(0)).c_str());
    CHILD_EXPECT(read_file(dac(1)) == "1", "dac y '%s'", read_file(dac(1)).c_str());
    CHILD_EXPECT(io.delivered_voltage(0) == 50.0, "delivered x %g", io.delivered_voltage(0));
    CHILD_EXPECT(io.end_tick(1) && std::string(io.fault()).empty(), "fault '%s'", io.fault());
    return failures;
  });
  if (result == 77) GTEST_SKIP() << "no private mount namespace here (needs root)";
  EXPECT_EQ(result, 0) << "failed checks in the child (stderr)";
}

// The runner over the loopback: a plant thread plays the tube as a first-order lag (0.2 of the
// way per period) to V / (force_factor K) for V = 20 x the DAC's command, tip = tube, writing
// the ADC's files from the DAC's; the collocated law moves both axes toward (2, -1) µm; the run
// ends with the DAC at the safe code (mid-scale, 0 V). Then the tip's channel vanishes mid-run
// (a device unplugged): the run ends at once on the fault naming it, the DAC safe.
TEST(RtIioPlantIo, TheRunnerClosesTheLoopOverTheLocalBackendAndGoesSafeOnALostChannel) {
  const int result = in_private_sysfs([] {
    int failures = 0;
    RunnerOptions options;
    options.controller.sample_period = 5e-4;
    options.controller.law = EmbeddedLaw::kCollocated;
    options.controller.Kt = 5.0;
    options.controller.bt = options.controller.damping;  // no velocity term on the lag
    options.controller.max_stale_steps = 1000;
    options.duration = 0.25;
    options.setpoint[0] = 2e-6;
    options.setpoint[1] = -1e-6;
    IioPlantIo io(parse_iio_config(rig_config("local:"), "rig.conf"), options.controller);
    std::atomic<bool> running{true};
    std::thread plant([&running] {
      const double metres_per_volt = 1.0 / (0.7557e6 * 27.5713);
      double position[2] = {0.0, 0.0};
      while (running.load()) {
        for (int a = 0; a < 2; ++a) {
          // libiio rewrites the DAC's file in place: an empty read is a write under way.
          const std::string text = read_file(dac(a));
          if (text.empty()) continue;
          const double command = (std::atof(text.c_str()) - 32768.0) / 3276.7;
          position[a] += 0.2 * (20.0 * command * metres_per_volt - position[a]);
          const std::string code = std::to_string(std::llround(position[a] * 1e9));
          write_file(adc(a), code);  // tip
          write_file(adc(2 + a), a == 1 ? std::to_string(std::llround(position[a] * 1e9) + 5)
                                        : code);  // tube (y: zero at 5 counts)
        }
        std::this_thread::sleep_for(std::chrono::microseconds(500));
      }
    });
    MonotonicClock clock;
    const RunnerResult run = run_realtime(io, options, clock, nullptr, nullptr);
    running = false;
    plant.join();
    CHILD_EXPECT(run.fault.empty(), "fault '%s'", run.fault.c_str());
    CHILD_EXPECT(run.ticks == 500, "ticks %lld", static_cast<long long>(run.ticks));
    CHILD_EXPECT((run.status_union[0] & kFaultMask) == 0, "status x %u", run.status_union[0]);
    CHILD_EXPECT(run.final_tip[0] > 0.1e-6, "final tip x %g", run.final_tip[0]);
    CHILD_EXPECT(run.final_tip[1] < -0.05e-6, "final tip y %g", run.final_tip[1]);
    CHILD_EXPECT(read_file(dac(0)) == "32768" && read_file(dac(1)) == "32768",
                 "safe codes '%s' '%s'", read_file(dac(0)).c_str(), read_file(dac(1)).c_str());
    CHILD_EXPECT(run.delivered_after_stop[0] == 0.0, "delivered %g", run.delivered_after_stop[0]);

    // The tip x channel vanishes after 0.1 s of a 10 s run.
    std::thread unplug([] {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      std::remove(adc(0).c_str());
    });
    options.duration = 10.0;
    const std::int64_t started = monotonic_ns();
    const RunnerResult lost = run_realtime(io, options, clock, nullptr, nullptr);
    const double elapsed = static_cast<double>(monotonic_ns() - started) * 1e-9;
    unplug.join();
    CHILD_EXPECT(lost.fault == "iio: reading tip_x (adc:voltage0) failed: No such file or "
                               "directory (2)",
                 "fault '%s'", lost.fault.c_str());
    CHILD_EXPECT(elapsed < 2.0, "elapsed %g s", elapsed);
    CHILD_EXPECT(read_file(dac(0)) == "32768", "safe code '%s'", read_file(dac(0)).c_str());
    return failures;
  });
  if (result == 77) GTEST_SKIP() << "no private mount namespace here (needs root)";
  EXPECT_EQ(result, 0) << "failed checks in the child (stderr)";
}

}  // namespace
}  // namespace phrod::rt
