// The words of a verdict (diagnosis.hpp); what each verdict means: docs/diagnose.md §V.
#include "lever/estimation/diagnosis.hpp"

namespace lever {

std::string verdict_name(Verdict verdict) {
  switch (verdict) {
    case Verdict::kComplete: return "complete";
    case Verdict::kExplained: return "explained";
    case Verdict::kUnexplained: return "unexplained";
  }
  return "unexplained";
}

}  // namespace lever
