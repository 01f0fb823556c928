#pragma once
// PLplot, loaded on demand (private to src/report). The tools do not link PLplot:
// its library and the chain it needs (freetype, png, qhull, ltdl, ...) cost every command
// several milliseconds of dynamic loading although only --plot draws. The first PlotSession
// dlopen()s the library (LEVER_PLPLOT_SONAME, the soname found at configure time) and looks
// up the functions below; drawing code calls them through the table, with the same names as
// PLplot's own macros:
//
//   PlotSession session(path, w, h, palette);
//   const PlplotApi& pl = session.pl();   // or plplot() in a helper called inside a session
//   pl.plcol0(1);
//   pl.plline(n, x, y);
//
// A drawing file includes this header, never calls PLplot directly and needs no PLplot link.
// plplot.h is included for its types and declarations only (plcol0 is a macro for c_plcol0,
// so `pl.plcol0` names the member `c_plcol0` and `decltype(&::plcol0)` the real signature).

#include <plplot.h>

namespace lever {

// X(macro name, symbol in libplplot): every PLplot function the figures use.
#define LEVER_PLPLOT_FUNCTIONS(X)     \
  X(pladv, "c_pladv")                 \
  X(plbox, "c_plbox")                 \
  X(plcol0, "c_plcol0")               \
  X(plend, "c_plend")                 \
  X(plend1, "c_plend1")               \
  X(plerry, "c_plerry")               \
  X(plfill, "c_plfill")               \
  X(plfont, "c_plfont")               \
  X(plgchr, "c_plgchr")               \
  X(plgDevs, "plgDevs")               \
  X(plgstrm, "c_plgstrm")             \
  X(plinit, "c_plinit")               \
  X(pllab, "c_pllab")                 \
  X(pllegend, "c_pllegend")           \
  X(plline, "c_plline")               \
  X(pllsty, "c_pllsty")               \
  X(plmkstrm, "c_plmkstrm")           \
  X(plmtex, "c_plmtex")               \
  X(plpoin, "c_plpoin")               \
  X(plptex, "c_plptex")               \
  X(plsabort, "plsabort")             \
  X(plschr, "c_plschr")               \
  X(plscmap0, "c_plscmap0")           \
  X(plscolbg, "c_plscolbg")           \
  X(plsdev, "c_plsdev")               \
  X(plsetopt, "c_plsetopt")           \
  X(plsfnam, "c_plsfnam")             \
  X(plspage, "c_plspage")             \
  X(plssym, "c_plssym")               \
  X(plstring, "c_plstring")           \
  X(plsstrm, "c_plsstrm")             \
  X(plvpor, "c_plvpor")               \
  X(plwidth, "c_plwidth")             \
  X(plwind, "c_plwind")

struct PlplotApi {
#define LEVER_PLPLOT_MEMBER(name, symbol) decltype(&::name) name = nullptr;
  LEVER_PLPLOT_FUNCTIONS(LEVER_PLPLOT_MEMBER)
#undef LEVER_PLPLOT_MEMBER
};

/// The loaded table: loads PLplot on the first call (thread-safe), then returns the same
/// table. Throws std::runtime_error "cannot load PLplot (SONAME): WHY" when the library or a
/// function is missing. Draw only inside a PlotSession (it holds the one PLplot mutex).
const PlplotApi& plplot();

}  // namespace lever
