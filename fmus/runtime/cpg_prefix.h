/* Source-code FMUs linked into one program: with FMI2_FUNCTION_PREFIX or FMI3_FUNCTION_PREFIX
 * defined (FMI 2.0 section 2.1.1, FMI 3.0 section 2.2.1), the standard's headers prefix the
 * FMI functions, and this header prefixes every other external name of the runtime and the
 * model (the sampled blocks' primitives are static inline, no external names), so that two
 * FMUs never define the same symbol. Without a prefix the names are unchanged. A test checks
 * that every external symbol carries the prefix. */
#ifndef CPG_PREFIX_H
#define CPG_PREFIX_H

#if defined(FMI2_FUNCTION_PREFIX)
#define CPG_PREFIX FMI2_FUNCTION_PREFIX
#elif defined(FMI3_FUNCTION_PREFIX)
#define CPG_PREFIX FMI3_FUNCTION_PREFIX
#endif

#ifdef CPG_PREFIX
#define CPG_PASTE_(a, b) a##b
#define CPG_PASTE(a, b) CPG_PASTE_(a, b)
#define CPG_NAME(name) CPG_PASTE(CPG_PREFIX, name)
#define inst_alive CPG_NAME(inst_alive)
#define inst_allowed CPG_NAME(inst_allowed)
#define inst_begin CPG_NAME(inst_begin)
#define inst_check_count CPG_NAME(inst_check_count)
#define inst_completed_step CPG_NAME(inst_completed_step)
#define inst_deserialize CPG_NAME(inst_deserialize)
#define inst_directional CPG_NAME(inst_directional)
#define inst_do_step CPG_NAME(inst_do_step)
#define inst_enter_init CPG_NAME(inst_enter_init)
#define inst_exit_init CPG_NAME(inst_exit_init)
#define inst_free CPG_NAME(inst_free)
#define inst_free_state CPG_NAME(inst_free_state)
#define inst_get CPG_NAME(inst_get)
#define inst_get_derivatives CPG_NAME(inst_get_derivatives)
#define inst_get_nominals CPG_NAME(inst_get_nominals)
#define inst_get_state CPG_NAME(inst_get_state)
#define inst_get_states CPG_NAME(inst_get_states)
#define inst_log CPG_NAME(inst_log)
#define inst_new CPG_NAME(inst_new)
#define inst_no_such_type CPG_NAME(inst_no_such_type)
#define inst_partials CPG_NAME(inst_partials)
#define inst_reset CPG_NAME(inst_reset)
#define inst_serialize CPG_NAME(inst_serialize)
#define inst_serialized_size CPG_NAME(inst_serialized_size)
#define inst_set CPG_NAME(inst_set)
#define inst_set_state CPG_NAME(inst_set_state)
#define inst_set_states CPG_NAME(inst_set_states)
#define inst_set_time CPG_NAME(inst_set_time)
#define inst_update_discrete CPG_NAME(inst_update_discrete)
#define model_check CPG_NAME(model_check)
#define model_check_discrete CPG_NAME(model_check_discrete)
#define model_derivatives CPG_NAME(model_derivatives)
#define model_evaluate CPG_NAME(model_evaluate)
#define model_info CPG_NAME(model_info)
#define model_init_discrete CPG_NAME(model_init_discrete)
#define model_jacobian CPG_NAME(model_jacobian)
#define model_outputs CPG_NAME(model_outputs)
#define model_prepare CPG_NAME(model_prepare)
#define model_sample CPG_NAME(model_sample)
#endif

#endif
