// One classic eye-in-hand IBVS control step with ViSP (vpServo), timed: the in-run reference of
// `qpservo bench step`.
//
// The step (Chaumette & Hutchinson 2006; Chaumette 2014, eq. 8), as ViSP computes it:
//   q_dot = -lambda J^+ (s - s*),  J = L_s(s, Z) cVe eJe   (vpServo::EYEINHAND_L_cVe_eJe, CURRENT)
// for N image points s = (x, y) = (X/Z, Y/Z); J^+ drops singular values below 1e-6 sigma_max.
//
// One timed step = the N current features rebuilt from the points' camera coordinates
// (vpFeaturePoint::buildFrom(x, y, Z)) + set_cVe + set_eJe + computeControlLaw().
// Two QP-free references of the same work, timed in the same blocks:
//   "pinv":    J.pseudoInverse(J^+, sv, 1e-6, imJ, imJt) of the (2N x n) task Jacobian alone, as
//              vpServo calls it;
//   "by hand": the same law written with vpMatrix (L filled, J = L cVe eJe, pseudo-inverse,
//              -lambda J^+ e) without vpServo.
//
// Input (stdin, whitespace-separated; keys in this order, numbers as printed by repr):
//   n <joints> points <N> gain <lambda [1/s]> warmup <calls> repeats <calls> blocks <count>
//   cVe <36 numbers, row-major>  eJe <6 n numbers, row-major>
//   current <N x 3: X Y Z [m] of each point in the current camera>
//   desired <N x 3: X Y Z [m] of each point in the desired camera>
// Output (stdout): one JSON object: ViSP's version, the three kinds' per-call times [us] (all
// blocks, in order) with their median and p90, and the q_dot of the vpServo and by-hand laws.
// Errors (bad input, Z <= 0, non-finite numbers): a message on stderr and exit status 2.

#include <visp3/core/vpColVector.h>
#include <visp3/core/vpConfig.h>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpMatrix.h>
#include <visp3/core/vpVelocityTwistMatrix.h>
#include <visp3/visual_features/vpFeaturePoint.h>
#include <visp3/vs/vpServo.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#define QPSERVO_STR2(x) #x
#define QPSERVO_STR(x) QPSERVO_STR2(x)

namespace {

[[noreturn]] void fail(const std::string &message)
{
  std::cerr << "ibvs_step: " << message << std::endl;
  std::exit(2);
}

void expect_key(const char *key)
{
  std::string word;
  if (!(std::cin >> word) || word != key)
    fail(std::string("expected key '") + key + "', got '" + word + "'");
}

double read_number(const char *what)
{
  std::string word;
  if (!(std::cin >> word))
    fail(std::string("missing number for ") + what);
  char *end = nullptr;
  const double value = std::strtod(word.c_str(), &end);
  if (end == word.c_str() || *end != '\0')
    fail(std::string("not a number for ") + what + ": '" + word + "'");
  if (!std::isfinite(value))
    fail(std::string("non-finite number for ") + what + ": '" + word + "'");
  return value;
}

long read_count(const char *key, long min_value, long max_value)
{
  expect_key(key);
  const double value = read_number(key);
  if (value != std::floor(value) || value < min_value || value > max_value)
    fail(std::string(key) + " must be an integer in [" + std::to_string(min_value) + ", " +
         std::to_string(max_value) + "], got " + std::to_string(value));
  return static_cast<long>(value);
}

std::vector<double> read_numbers(const char *key, std::size_t count)
{
  expect_key(key);
  std::vector<double> values(count);
  for (std::size_t i = 0; i < count; ++i)
    values[i] = read_number(key);
  return values;
}

double percentile(std::vector<double> t, double p) // linear interpolation, as numpy.percentile
{
  std::sort(t.begin(), t.end());
  const double position = p / 100.0 * static_cast<double>(t.size() - 1);
  const std::size_t below = static_cast<std::size_t>(std::floor(position));
  const std::size_t above = std::min(below + 1, t.size() - 1);
  return t[below] + (position - static_cast<double>(below)) * (t[above] - t[below]);
}

void print_array(const char *name, const std::vector<double> &values, const char *format)
{
  std::printf("\"%s\": [", name);
  for (std::size_t i = 0; i < values.size(); ++i) {
    std::printf(i ? ", " : "");
    std::printf(format, values[i]);
  }
  std::printf("]");
}

void print_times(const char *name, const std::vector<double> &t)
{
  std::printf("\"%s\": {\"median_us\": %.6g, \"p90_us\": %.6g, ", name, percentile(t, 50.0),
              percentile(t, 90.0));
  print_array("times_us", t, "%.4g");
  std::printf("}");
}

std::vector<double> to_vector(const vpColVector &v)
{
  std::vector<double> out(v.getRows());
  for (unsigned int i = 0; i < v.getRows(); ++i)
    out[i] = v[i];
  return out;
}

} // namespace

int main()
{
  std::ios::sync_with_stdio(false);
  const long n = read_count("n", 1, 64);
  const long N = read_count("points", 1, 4096);
  expect_key("gain");
  const double gain = read_number("gain");
  if (!(gain > 0.0))
    fail("gain must be > 0, got " + std::to_string(gain));
  const long warmup = read_count("warmup", 0, 1000000);
  const long repeats = read_count("repeats", 1, 10000000);
  const long blocks = std::min(read_count("blocks", 1, 10000), repeats);
  const std::vector<double> cVe_values = read_numbers("cVe", 36);
  const std::vector<double> eJe_values = read_numbers("eJe", 6 * static_cast<std::size_t>(n));
  const std::vector<double> cP = read_numbers("current", 3 * static_cast<std::size_t>(N));
  const std::vector<double> cdP = read_numbers("desired", 3 * static_cast<std::size_t>(N));
  for (long i = 0; i < N; ++i)
    if (!(cP[3 * i + 2] > 0.0) || !(cdP[3 * i + 2] > 0.0))
      fail("point " + std::to_string(i) + " has Z <= 0 (current " + std::to_string(cP[3 * i + 2]) +
           ", desired " + std::to_string(cdP[3 * i + 2]) + "): it must be in front of the camera");

  vpVelocityTwistMatrix cVe;
  vpMatrix cVe_matrix(6, 6), eJe(6, static_cast<unsigned int>(n));
  for (unsigned int r = 0; r < 6; ++r) {
    for (unsigned int c = 0; c < 6; ++c)
      cVe[r][c] = cVe_matrix[r][c] = cVe_values[6 * r + c];
    for (unsigned int c = 0; c < static_cast<unsigned int>(n); ++c)
      eJe[r][c] = eJe_values[static_cast<std::size_t>(n) * r + c];
  }

  // the task: N point features, their desired values, eye-in-hand with cVe and eJe given
  std::vector<vpFeaturePoint> s(static_cast<std::size_t>(N)), sd(static_cast<std::size_t>(N));
  vpServo task;
  task.setServo(vpServo::EYEINHAND_L_cVe_eJe);
  task.setInteractionMatrixType(vpServo::CURRENT, vpServo::PSEUDO_INVERSE);
  task.setLambda(gain);
  for (long i = 0; i < N; ++i) {
    const double *P = &cP[3 * i], *Pd = &cdP[3 * i];
    s[i].buildFrom(P[0] / P[2], P[1] / P[2], P[2]);
    sd[i].buildFrom(Pd[0] / Pd[2], Pd[1] / Pd[2], Pd[2]);
    task.addFeature(s[i], sd[i]);
  }

  vpColVector q_dot;
  auto servo_step = [&]() {
    for (long i = 0; i < N; ++i) {
      const double *P = &cP[3 * i];
      s[i].buildFrom(P[0] / P[2], P[1] / P[2], P[2]);
    }
    task.set_cVe(cVe);
    task.set_eJe(eJe);
    q_dot = task.computeControlLaw();
  };

  // "by hand": the same law with vpMatrix alone (image point interaction matrix, Chaumette &
  // Hutchinson 2006, eq. 11)
  const unsigned int k = 2 * static_cast<unsigned int>(N);
  vpMatrix L(k, 6), J, J_pinv;
  vpColVector error(k), q_dot_by_hand;
  auto by_hand_step = [&]() {
    for (unsigned int i = 0; i < static_cast<unsigned int>(N); ++i) {
      const double *P = &cP[3 * i], *Pd = &cdP[3 * i];
      const double x = P[0] / P[2], y = P[1] / P[2], iZ = 1.0 / P[2];
      double *Lx = L[2 * i], *Ly = L[2 * i + 1];
      Lx[0] = -iZ, Lx[1] = 0.0, Lx[2] = x * iZ, Lx[3] = x * y, Lx[4] = -(1.0 + x * x), Lx[5] = y;
      Ly[0] = 0.0, Ly[1] = -iZ, Ly[2] = y * iZ, Ly[3] = 1.0 + y * y, Ly[4] = -x * y, Ly[5] = -x;
      error[2 * i] = x - Pd[0] / Pd[2];
      error[2 * i + 1] = y - Pd[1] / Pd[2];
    }
    J = L * cVe_matrix * eJe;
    J.pseudoInverse(J_pinv, 1e-6);
    q_dot_by_hand = -gain * (J_pinv * error);
  };

  // "pinv": the pseudo-inverse of the task Jacobian alone, as vpServo calls it
  by_hand_step();
  const vpMatrix J_fixed = J;
  vpMatrix J_fixed_pinv, imJ, imJt;
  vpColVector sv;
  auto pinv_step = [&]() { J_fixed.pseudoInverse(J_fixed_pinv, sv, 1e-6, imJ, imJt); };

  using clock = std::chrono::steady_clock;
  auto time_calls = [](auto &&fn, long calls, std::vector<double> &out) {
    for (long c = 0; c < calls; ++c) {
      const auto t0 = clock::now();
      fn();
      const auto t1 = clock::now();
      out.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    }
  };

  for (long w = 0; w < warmup; ++w) {
    servo_step();
    pinv_step();
    by_hand_step();
  }
  std::vector<double> t_servo, t_pinv, t_by_hand;
  t_servo.reserve(repeats), t_pinv.reserve(repeats), t_by_hand.reserve(repeats);
  for (long b = 0; b < blocks; ++b) { // the three kinds alternate block by block
    const long calls = repeats / blocks + (b < repeats % blocks ? 1 : 0);
    time_calls(servo_step, calls, t_servo);
    time_calls(pinv_step, calls, t_pinv);
    time_calls(by_hand_step, calls, t_by_hand);
  }

  servo_step();
  by_hand_step();
  std::printf("{\"visp_version\": \"%s\", \"n\": %ld, \"points\": %ld, \"gain\": %.17g, \"warmup\": %ld, "
              "\"repeats\": %ld, \"blocks\": %ld, \"rank\": %u, ",
              QPSERVO_STR(VISP_VERSION), n, N, gain, warmup, repeats, blocks, task.getTaskRank());
  print_array("q_dot", to_vector(q_dot), "%.17g");
  std::printf(", ");
  print_array("q_dot_by_hand", to_vector(q_dot_by_hand), "%.17g");
  std::printf(", ");
  print_times("step", t_servo);
  std::printf(", ");
  print_times("pinv", t_pinv);
  std::printf(", ");
  print_times("by_hand", t_by_hand);
  std::printf("}\n");
  return 0;
}
