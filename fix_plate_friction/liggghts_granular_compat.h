/* ----------------------------------------------------------------------
   heleshaw project: include before any header of LIGGGHTS's granular
   factories (granular_pair_style.h, granular_wall.h, pair_gran_proxy.h).
------------------------------------------------------------------------- */

#ifndef HELESHAW_LIGGGHTS_GRANULAR_COMPAT_H
#define HELESHAW_LIGGGHTS_GRANULAR_COMPAT_H

// contact_model_constants.h (included by the factories' utils.h) lists the contact
// models from style_*.h files that a LIGGGHTS build tree generates and the installed
// headers lack; utils.h uses only the four *_OFF constants of it, defined here with
// its values (internal linkage, as there).
#define CONTACT_MODEL_CONSTANTS_H_
namespace LIGGGHTS {
namespace ContactModels {
static const int NORMAL_OFF = 9;
static const int TANGENTIAL_OFF = 0;
static const int COHESION_OFF = 0;
static const int ROLLING_OFF = 0;
}
}

#endif
