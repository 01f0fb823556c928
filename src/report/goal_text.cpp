// The words of a goal decision (goal_text.hpp).
#include "lever/report/goal_text.hpp"

#include <fmt/format.h>

namespace lever {

std::string probability_text(double p) { return fmt::format("{:.3f}", p); }

std::string decision_word(GoalDecision d) {
  switch (d) {
    case GoalDecision::kMeets: return "meets";
    case GoalDecision::kExceeds: return "EXCEEDS";
    case GoalDecision::kUndecided: break;
  }
  return "undecided";
}

std::string decision_class(GoalDecision d) {
  switch (d) {
    case GoalDecision::kMeets: return "within";
    case GoalDecision::kExceeds: return "exceeds";
    case GoalDecision::kUndecided: break;
  }
  return "undecided";
}

std::string goal_sentence(const GoalAssessment& g) {
  const char* on = g.decision == GoalDecision::kUndecided ? "on" : "";
  return fmt::format("{}{}{} the {:g} mrad/s goal: P(total > {:g} mrad/s) = {} (meets below {:g}, exceeds above {:g}); "
                     "total {:.2f} to {:.2f} mrad/s at {:g}%",
                     decision_word(g.decision), *on ? " " : "", on, g.goal_mrad_s, g.goal_mrad_s, probability_text(g.p_exceeds),
                     1.0 - g.confidence, g.confidence, g.rate_low_mrad_s, g.rate_high_mrad_s, 100.0 * g.confidence);
}

}  // namespace lever
